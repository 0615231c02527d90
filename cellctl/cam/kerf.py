"""Kerf / tool-radius compensation (mm): outer contours grow, holes shrink, by half the kerf.

The offset is built exactly from the contour's own lines and arcs (:mod:`cellctl.cam.offset`):
lines stay lines, arcs stay arcs about their centres, an outside corner becomes an arc of radius
kerf/2 about the corner, an inside corner a sharp trim. Every contour at once, then checked: a
contour whose offset collapses a segment or crosses itself — a slot narrower than the kerf, a hole
that vanishes or splits — is offset by shapely's buffer (GEOS) on its polygon instead, robust on
such features, and refitted to lines and arcs. A feature that vanishes or splits under the offset
is reported, never silently dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from cellctl.cam.biarc import fit_polyline
from cellctl.cam.contours import Contour
from cellctl.cam.offset import merge_collinear, offset_rings, rings_valid
from cellctl.cam.segments import Segments, Source, flatten, signed_area, signed_areas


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
    # the buffer's own chords, and the polygon's along arcs, well inside the refit's tolerance
    fine = min(chord, arc_fit / 5.0)
    poly = c.polygon
    if np.any(c.seg.bulge != 0):
        poly = shapely.make_valid(shapely.Polygon(flatten(c.seg, fine)))
    geom = poly.buffer(dist, quad_segs=_quad_segs(radius, fine), join_style="round")
    rings = _rings(geom)
    where = f"{sources[src].describe()} at ({c.seg.start[0][0]:.3f}, {c.seg.start[0][1]:.3f}) mm"
    if not rings:
        return Offset(index, [], "vanished",
                      f"{c.role} {where} ({c.area:.3f} mm^2) vanishes under a {2 * radius:.3f} mm kerf: not cut")
    paths, regions = [], []
    for ring in rings:
        seg = fit_polyline(ring, arc_fit, src, mid_tol=arc_fit + fine)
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


def exact_offsets(contours: list[Contour], radius: float, chord: float
                  ) -> list[tuple[Segments, shapely.Polygon] | None]:
    """The exact offset of every contour by ``radius`` mm (outer out, holes in) as one counter-clockwise
    path and its chord polygon (within ``chord`` mm), or None where it needs the general buffer."""
    n = len(contours)
    if n == 0:
        return []
    counts = np.array([len(c.seg) for c in contours])
    allseg = Segments.concat([c.seg for c in contours])
    owner = np.repeat(np.arange(n), counts)
    # contours are counter-clockwise: outward is to the right of travel, into a hole to the left
    dist = np.array([radius if c.role == "outer" else -radius for c in contours])
    allseg, owner = merge_collinear(allseg, owner)
    out, ring, done = offset_rings(allseg, owner, n, dist)
    valid, _, polys = rings_valid(out, ring, n, chord)
    area = signed_areas(out, ring, n) if len(out) else np.zeros(n)
    before = np.array([c.area for c in contours])
    grows = np.where(dist > 0, area > before, (area > 0) & (area < before))
    good = done & valid & grows
    pieces = np.split(np.arange(len(out)), np.cumsum(np.bincount(ring, minlength=n))[:-1])
    return [(out.take(idx), polys[k]) if good[k] else None for k, idx in enumerate(pieces)]


def compensate(contours: list[Contour], kerf: float, chord: float, arc_fit: float,
               sources: list[Source]) -> list[Offset]:
    """Offsets of every contour for a cut of width ``kerf`` mm (tool radius kerf / 2): exact where
    :func:`exact_offsets` can, else by :func:`offset_contour`."""
    radius = kerf / 2.0
    if radius <= 0:
        return [offset_contour(c, i, radius, chord, arc_fit, sources) for i, c in enumerate(contours)]
    exact = exact_offsets(contours, radius, chord)
    return [Offset(i, [ex[0]], regions=[ex[1]]) if ex is not None
            else offset_contour(c, i, radius, chord, arc_fit, sources)
            for i, (c, ex) in enumerate(zip(contours, exact))]


__all__ = ["Offset", "compensate", "exact_offsets", "offset_contour"]
