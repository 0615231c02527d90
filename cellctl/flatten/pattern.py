"""The cutting pattern: outline and cut loops on layer CUT, reference lines and grain arrow on MARK.

DXF R2010 written with ezdxf, ``$INSUNITS = 4`` (mm). CUT geometry is closed LWPOLYLINE loops in mm,
simplified (Douglas-Peucker, shapely) within ``tolerance`` mm of the flat mesh's boundary; MARK
holds open LWPOLYLINEs. The CAM stage reads this file.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path

import ezdxf
import numpy as np
import shapely

from cellctl.errors import GeometryError
from cellctl.fsio import atomic_write_text

CUT_LAYER = "CUT"
MARK_LAYER = "MARK"


@dataclass(frozen=True)
class Pattern:
    """Planar pattern geometry, mm: ``outline`` (k, 2) closed (first point not repeated), interior
    ``cuts`` (closed loops), ``marks`` (open reference polylines), ``grain`` arrow (start, end)."""

    outline: np.ndarray
    cuts: list[np.ndarray] = field(default_factory=list)
    marks: list[np.ndarray] = field(default_factory=list)
    grain: tuple[np.ndarray, np.ndarray] | None = None


def simplify_loop(loop: np.ndarray, tolerance: float) -> np.ndarray:
    """Closed polygon (k, 2) mm simplified so no point moves more than ``tolerance`` mm."""
    if tolerance <= 0:
        return np.asarray(loop, dtype=float)
    ring = shapely.LinearRing(np.asarray(loop, dtype=float))
    simple = shapely.simplify(ring, tolerance, preserve_topology=True)
    pts = np.asarray(simple.coords)[:-1]
    return pts if len(pts) >= 3 else np.asarray(loop, dtype=float)


def arrow(start: np.ndarray, end: np.ndarray, head: float = 0.15) -> np.ndarray:
    """Polyline (5, 2) mm drawing an arrow from ``start`` to ``end`` with a head ``head`` x its length."""
    s, e = np.asarray(start, float), np.asarray(end, float)
    d = e - s
    back = -d * head
    left = np.array([-back[1], back[0]]) * 0.5
    return np.array([s, e, e + back + left, e, e + back - left])


def dxf_text(pattern: Pattern, tolerance: float = 0.01) -> str:
    """The pattern as DXF text (R2010, mm)."""
    if len(pattern.outline) < 3:
        raise GeometryError("pattern outline has fewer than 3 points")
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    doc.header["$MEASUREMENT"] = 1
    doc.layers.add(CUT_LAYER, color=1)
    doc.layers.add(MARK_LAYER, color=5)
    msp = doc.modelspace()
    for loop in [pattern.outline, *pattern.cuts]:
        msp.add_lwpolyline(simplify_loop(loop, tolerance).tolist(), close=True, dxfattribs={"layer": CUT_LAYER})
    for line in pattern.marks:
        msp.add_lwpolyline(np.asarray(line, float).tolist(), close=False, dxfattribs={"layer": MARK_LAYER})
    if pattern.grain is not None:
        msp.add_lwpolyline(arrow(*pattern.grain).tolist(), close=False, dxfattribs={"layer": MARK_LAYER})
    buf = io.StringIO()
    doc.write(buf)
    return buf.getvalue()


def write_dxf(path: str | Path, pattern: Pattern, tolerance: float = 0.01) -> None:
    """Write the pattern DXF atomically (``tolerance`` mm for the outline simplification)."""
    atomic_write_text(path, dxf_text(pattern, tolerance))
