"""Closed chains to parts with holes by true polygon containment (shapely), lengths mm.

Even nesting depth is an outer contour, odd depth a hole of the contour around
it; an island inside a hole is a new part. Self-intersecting contours are refused
with the entity next to the crossing.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.strtree import STRtree

from cellctl.cam.chaining import Chain
from cellctl.cam.segments import Segments, Source, arc_geometry, flatten, signed_areas, sweep
from cellctl.errors import GeometryError


@dataclass
class Contour:
    """One closed contour: counter-clockwise as stored; ``role`` outer|hole; ``parent`` index or -1."""

    seg: Segments
    area: float                 # mm^2, > 0
    polygon: shapely.Polygon    # linearised within the chord tolerance
    role: str = "outer"
    parent: int = -1            # the contour immediately around this one
    depth: int = 0
    part: int = -1              # index of the part (outer contour) it belongs to


@dataclass
class Part:
    outer: int                  # contour index
    holes: list[int] = field(default_factory=list)


def _where(seg: Segments, sources: list[Source], point: np.ndarray) -> str:
    """The source entity of the segment nearest to ``point`` (by its ends and midpoint)."""
    cand = np.concatenate([seg.start, seg.end, 0.5 * (seg.start + seg.end)])
    i = int(np.argmin(np.hypot(*(cand - point).T))) % len(seg)
    return sources[int(seg.src[i])].describe()


def build_contours(chains: list[Chain], sources: list[Source], chord: float, path: str = "") -> list[Contour]:
    """Closed chains as counter-clockwise contours with polygons; raises GeometryError on self-intersection."""
    closed = [c for c in chains if c.closed]
    if not closed:
        return []
    counts = np.array([len(c.seg) for c in closed])
    owner = np.repeat(np.arange(len(closed)), counts)
    areas = signed_areas(Segments.concat([c.seg for c in closed]), owner, len(closed))
    segs = [c.seg if a >= 0 else c.seg.reversed() for c, a in zip(closed, areas)]
    allseg = Segments.concat(segs)
    # flatten every contour in one vectorised call, then split per contour
    pts = flatten(allseg, chord, include_end=False)
    # number of points per segment as flatten made them
    per_seg = _points_per_segment(allseg, chord)
    pt_owner = np.repeat(owner, per_seg)
    out: list[Contour] = []
    rings = shapely.linearrings(pts, indices=pt_owner) if len(pts) else []
    polys = shapely.polygons(rings)
    valid = shapely.is_valid(polys)
    for k in np.nonzero(~valid)[0].tolist():
        why = shapely.is_valid_reason(polys[k])
        if why.startswith("Too few points"):
            continue  # a closed chain without area (there and back): left out, see the open-contour report
        m = re.search(r"\[([-\d.eE+]+) ([-\d.eE+]+)\]", why)
        at = np.array([float(m.group(1)), float(m.group(2))]) if m else segs[k].start[0]
        raise GeometryError(f"{path}: self-intersecting contour at ({at[0]:.3f}, {at[1]:.3f}) mm near "
                            f"{_where(segs[k], sources, at)}: {why.split('[')[0].strip()}")
    for k, s in enumerate(segs):
        if not valid[k]:
            continue
        out.append(Contour(s, float(abs(areas[k])), polys[k]))
    return out


def _points_per_segment(seg: Segments, tol: float) -> np.ndarray:
    _, radius = arc_geometry(seg.start, seg.end, seg.bulge)
    sw = sweep(seg.bulge)
    r_safe = np.where(np.isfinite(radius), radius, 1.0)
    step = 2.0 * np.arccos(np.clip(1.0 - tol / np.maximum(r_safe, tol), -1.0, 1.0))
    n = np.where(seg.bulge != 0, np.ceil(np.abs(sw) / np.maximum(step, 1e-9)), 1).astype(np.int64)
    return np.clip(n, 1, 100000)


def nest(contours: list[Contour]) -> list[Part]:
    """Set role/parent/depth/part of each contour by true containment; return the parts (outer + holes).

    Contours that cross each other are not nested: each is cut as its own part.
    """
    n = len(contours)
    if n == 0:
        return []
    polys = np.array([c.polygon for c in contours], dtype=object)
    areas = np.array([c.area for c in contours])
    tree = STRtree(polys)
    inner, outer = tree.query(polys)  # pairs whose bounding boxes meet
    # a contour inside another of (nearly) equal area is a duplicate outline, not a hole
    ok = (inner != outer) & (areas[outer] > areas[inner] * (1 + 1e-9))
    inner, outer = inner[ok], outer[ok]
    # true containment, cheaply: a contour can only lie inside another if one of its points does
    # (one vectorised point-in-polygon test), and then it must be covered by it (GEOS)
    probe = np.array([c.seg.start[0] for c in contours])
    inside = shapely.contains_xy(polys[outer], probe[inner, 0], probe[inner, 1])
    inner, outer = inner[inside], outer[inside]
    if len(inner):  # the point test is only a filter: keep the pairs where the whole contour is covered
        covered = shapely.covered_by(polys[inner], polys[outer])
        inner, outer = inner[covered], outer[covered]
    depth = np.bincount(inner, minlength=n)
    parent = np.full(n, -1)
    if len(inner):
        o = np.lexsort((areas[outer], inner))  # per inner, the smallest container first
        inner_s, outer_s = inner[o], outer[o]
        first = np.ones(len(inner_s), dtype=bool)
        first[1:] = inner_s[1:] != inner_s[:-1]
        parent[inner_s[first]] = outer_s[first]
    parts: list[Part] = []
    index_of: dict[int, int] = {}
    for i in np.argsort(depth, kind="stable").tolist():
        c = contours[i]
        c.depth = int(depth[i])
        c.parent = int(parent[i])
        if c.depth % 2 == 0:
            c.role = "outer"
            index_of[i] = len(parts)
            c.part = len(parts)
            parts.append(Part(i))
        else:
            c.role = "hole"
            c.part = index_of[c.parent]
            parts[c.part].holes.append(i)
    return parts


__all__ = ["Contour", "Part", "build_contours", "nest"]
