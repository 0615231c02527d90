"""Kerf / tool-radius compensation (mm): outer contours grow, holes shrink, by half the kerf.

The offset itself is shapely's buffer (GEOS) on the contour polygon — robust at
sharp corners and on tiny features; the result is refitted to lines and arcs so
compensated arcs still come out as G2/G3. A feature that vanishes or splits under
the offset is reported, never silently dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from cellctl.cam.biarc import fit_polyline
from cellctl.cam.contours import Contour
from cellctl.cam.segments import Segments, Source, signed_area


@dataclass
class Offset:
    """Compensated toolpaths of one contour (counter-clockwise, mm) and what happened to it."""

    contour: int
    paths: list[Segments]
    status: str = "ok"          # ok | vanished | split
    message: str = ""
    regions: list[shapely.Polygon] | None = None  # the area inside each path (for lead checks)


def _quad_segs(radius: float, chord: float) -> int:
    if radius <= chord:
        return 2
    step = 2.0 * math.acos(1.0 - chord / radius)
    return max(2, int(math.ceil((math.pi / 2) / step)))


def _rings(geom: shapely.Geometry) -> list[np.ndarray]:
    if geom.is_empty:
        return []
    polys = list(geom.geoms) if hasattr(geom, "geoms") else [geom]
    out = []
    for p in polys:
        if p.geom_type != "Polygon" or p.is_empty:
            continue
        ring = shapely.get_coordinates(p.exterior)
        out.append(ring)
    return out


def offset_contour(c: Contour, index: int, radius: float, chord: float, arc_fit: float,
                   sources: list[Source]) -> Offset:
    """Offset contour ``c`` outward (outer) or inward (hole) by ``radius`` mm."""
    if radius <= 0:
        return Offset(index, [c.seg], regions=[c.polygon])
    src = int(c.seg.src[0])
    dist = radius if c.role == "outer" else -radius
    geom = c.polygon.buffer(dist, quad_segs=_quad_segs(radius, chord), join_style="round")
    rings = _rings(geom)
    where = f"{sources[src].describe()} at ({c.seg.start[0][0]:.3f}, {c.seg.start[0][1]:.3f}) mm"
    if not rings:
        return Offset(index, [], "vanished",
                      f"{c.role} {where} ({c.area:.3f} mm^2) vanishes under a {2 * radius:.3f} mm kerf: not cut")
    paths, regions = [], []
    for ring in rings:
        seg = fit_polyline(ring, arc_fit, src, mid_tol=arc_fit + chord)
        if len(seg) == 0:
            continue
        if signed_area(seg) < 0:
            seg = seg.reversed()
        paths.append(seg)
        regions.append(shapely.Polygon(ring))
    if len(paths) > 1:
        return Offset(index, paths, "split",
                      f"{c.role} {where} splits into {len(paths)} pieces under a {2 * radius:.3f} mm kerf",
                      regions)
    return Offset(index, paths, regions=regions)


def compensate(contours: list[Contour], kerf: float, chord: float, arc_fit: float,
               sources: list[Source]) -> list[Offset]:
    """Offsets of every contour for a cut of width ``kerf`` mm (tool radius kerf / 2)."""
    return [offset_contour(c, i, kerf / 2.0, chord, arc_fit, sources) for i, c in enumerate(contours)]


__all__ = ["Offset", "compensate", "offset_contour"]
