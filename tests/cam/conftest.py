"""Shared helpers of the CAM tests: drawings generated with ezdxf, and an independent G-code tracer.

The tracer re-reads our G-code with ``cellctl.gcode.Interpreter`` (the core's Grbl-semantics
interpreter, not the code that wrote it) and returns the cut path as points in work mm.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import ezdxf
import numpy as np
import pytest

from cellctl.gcode import Interpreter, arc_points, clean_line
from cellctl.profile import MachineProfile, load_profile


@pytest.fixture(autouse=True)
def _restore_logging():
    """``cellctl.cli.main`` points the root logger at a test's captured stderr; undo that afterwards."""
    root = logging.getLogger()
    saved = list(root.handlers), root.level
    yield
    root.handlers[:] = saved[0]
    root.setLevel(saved[1])

HERE = Path(__file__).parent
DATA = HERE.parent / "data" / "dxf"
TABLE = HERE / "profiles" / "table_1200.toml"


@pytest.fixture
def table() -> MachineProfile:
    return load_profile(TABLE)


@dataclass
class Run:
    """One stretch of cutting (tool down / on) traced from G-code: points in work mm, arcs checked."""

    points: np.ndarray           # (M, 2) work mm, densely sampled along the run
    z: float
    arc_radius_error: float      # max |r(start) - r(end)| over the run's arcs, mm


def trace(gcode: str, prof: MachineProfile, cut_below: float = 0.0, mode: str = "knife") -> list[Run]:
    """Cut runs of a program: for knife/router moves with work Z < ``cut_below``; for laser/plasma while M3/M4."""
    interp = Interpreter(position=prof.to_machine((0.0, 0.0, prof.safe_z)), wcs={"G54": prof.work_origin})
    runs: list[Run] = []
    cur: list[np.ndarray] = []
    cur_z = 0.0
    rerr = 0.0
    tool_on = False
    for n, raw in enumerate(gcode.splitlines(), start=1):
        line = clean_line(raw)
        if not line:
            continue
        for b in interp.execute(line, n):
            wco = np.array(b.wco)
            s = np.array(b.start) - wco
            e = np.array(b.end) - wco
            if mode in ("laser", "plasma"):
                cutting = interp.state.spindle in ("M3", "M4") and b.kind in ("line", "arc")
            else:
                cutting = b.kind in ("line", "arc") and s[2] < cut_below and e[2] < cut_below and \
                    abs(s[2] - e[2]) < 1e-9
            if not cutting:
                if cur:
                    runs.append(Run(np.vstack(cur), cur_z, rerr))
                cur, rerr = [], 0.0
                continue
            cur_z = float(s[2])
            if b.kind == "arc":
                c = np.array(b.center) - wco
                r0 = math.hypot(*(s[:2] - c[:2]))
                r1 = math.hypot(*(e[:2] - c[:2]))
                rerr = max(rerr, abs(r0 - r1))
                pts = np.array(arc_points(b, 0.0005))[:, :2] - wco[:2]
                cur.append(np.vstack([s[:2], pts]))
            else:
                k = max(2, int(np.hypot(*(e[:2] - s[:2])) / 0.5) + 1)
                f = np.linspace(0, 1, k)[:, None]
                cur.append(s[:2] + (e[:2] - s[:2]) * f)
        tool_on = interp.state.spindle in ("M3", "M4")
    if cur:
        runs.append(Run(np.vstack(cur), cur_z, rerr))
    del tool_on
    return runs


def dist_to_polygon_boundary(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance (mm) of points to a closed polyline (V, 2)."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    d = b - a
    rel = points[:, None, :] - a[None]
    t = np.clip(np.einsum("pij,ij->pi", rel, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0, 1)
    q = rel - t[..., None] * d[None]
    return np.sqrt(np.einsum("pij,pij->pi", q, q)).min(axis=1)


def make_dxf(path: Path, build: Callable[[ezdxf.document.Drawing], None], version: str = "R2010",
             units: int | None = 4) -> Path:
    """Write a drawing made by ``build(doc)`` (mm unless ``units`` says otherwise)."""
    doc = ezdxf.new(version)
    if units is not None:
        doc.header["$INSUNITS"] = units
    build(doc)
    doc.saveas(path)
    return path


def square(msp, x: float, y: float, size: float, layer: str = "0") -> None:
    msp.add_lwpolyline([(x, y), (x + size, y), (x + size, y + size), (x, y + size)], close=True,
                       dxfattribs={"layer": layer})


@pytest.fixture
def h():
    """The helpers above as one object (test modules cannot import conftest under importlib mode)."""
    from types import SimpleNamespace
    return SimpleNamespace(trace=trace, dist=dist_to_polygon_boundary, make_dxf=make_dxf, square=square,
                           DATA=DATA, TABLE=TABLE)
