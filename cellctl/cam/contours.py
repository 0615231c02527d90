"""Closed chains to parts with holes by true polygon containment (shapely), lengths mm.

Even nesting depth is an outer contour, odd depth a hole of the contour around
it; an island inside a hole is a new part. Self-intersecting contours are split into
simple ones and overlapping copies cut as their union (GEOS), each repair reported with
the place and the entity next to it.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from shapely.strtree import STRtree

from cellctl.cam.biarc import fit_polyline
from cellctl.cam.chaining import Chain
from cellctl.cam.segments import Segments, Source, flatten, points_per_segment, signed_area, signed_areas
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


@dataclass
class Repairs:
    """What :func:`build_contours` and :func:`merge_overlapping` mended instead of refusing (mm).

    ``notes``: one line per repair, naming the place and the entity. ``as_drawn``: pieces with no area
    (a spike, a there-and-back line) cut as drawn — no kerf, no leads.
    """

    notes: list[str] = field(default_factory=list)
    as_drawn: list[Segments] = field(default_factory=list)
    count: int = 0


def _crossing(why: str, seg: Segments) -> np.ndarray:
    m = re.search(r"\[([-\d.eE+]+) ([-\d.eE+]+)\]", why)
    return np.array([float(m.group(1)), float(m.group(2))]) if m else seg.start[0]


def build_contours(chains: list[Chain], sources: list[Source], chord: float, path: str = "",
                   repairs: Repairs | None = None, arc_fit: float = 0.005) -> list[Contour]:
    """Closed chains as counter-clockwise contours with polygons.

    A self-intersecting chain raises GeometryError naming the crossing and the nearest entity, unless
    ``repairs`` is given: then it is split into simple contours (GEOS make_valid, the area it encloses)
    with their arcs refitted within ``arc_fit``, and what encloses no area is kept in ``repairs.as_drawn``.
    """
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
    for k, s in enumerate(segs):
        if valid[k]:
            out.append(Contour(s, float(abs(areas[k])), polys[k]))
            continue
        why = shapely.is_valid_reason(polys[k])
        if why.startswith("Too few points"):
            continue  # a closed chain without area (there and back): left out, see the open-contour report
        at = _crossing(why, s)
        where = f"({at[0]:.3f}, {at[1]:.3f}) mm near {_where(s, sources, at)}"
        if repairs is None:
            raise GeometryError(f"{path}: self-intersecting contour at {where}: {why.split('[')[0].strip()}")
        before = len(repairs.as_drawn)
        pieces = _repair_ring(polys[k], s, chord, arc_fit, repairs)
        out.extend(pieces)
        repairs.count += 1
        repairs.notes.append(f"self-intersecting contour at {where} ({why.split('[')[0].strip()}): "
                             f"split into {len(pieces)} simple contour(s)"
                             + (", lines enclosing no area cut as drawn" if len(repairs.as_drawn) > before else ""))
    return out


def _src_lookup(seg: Segments, chord: float) -> Callable[[np.ndarray], np.ndarray]:
    """points (M, 2) -> src of the nearest original segment (by points along it)."""
    pts = flatten(seg, chord, include_end=False)
    src = np.repeat(seg.src, _points_per_segment(seg, chord))
    tree = cKDTree(np.vstack([pts, 0.5 * (seg.start + seg.end)]))
    src = np.concatenate([src, seg.src])
    return lambda q: src[tree.query(q)[1]] if len(q) else np.zeros(0, dtype=np.int64)


def _ring_segments(ring: np.ndarray, lookup: Callable[[np.ndarray], np.ndarray], chord: float,
                   arc_fit: float) -> Segments:
    """A closed coordinate ring (mm) as counter-clockwise lines/arcs, each segment naming its entity."""
    seg = fit_polyline(ring, arc_fit, 0, mid_tol=arc_fit + chord)
    if len(seg) and signed_area(seg) < 0:
        seg = seg.reversed()
    if len(seg):
        seg.src[:] = lookup(0.5 * (seg.start + seg.end))
    return seg


def _contours_of(geom: shapely.Geometry, lookup: Callable[[np.ndarray], np.ndarray], chord: float,
                 arc_fit: float) -> list[Contour]:
    """Every ring (exteriors and interiors) of the polygons in ``geom`` as a contour; nest() sorts roles."""
    out = []
    for p in shapely.get_parts(geom):
        if p.geom_type != "Polygon" or p.area <= 0:
            continue
        for ring in [p.exterior, *p.interiors]:
            coords = shapely.get_coordinates(ring)
            seg = _ring_segments(coords, lookup, chord, arc_fit)
            if len(seg) >= 2:
                poly = shapely.Polygon(coords)
                out.append(Contour(seg, float(abs(poly.area)), poly))
    return out


def _repair_ring(poly: shapely.Polygon, seg: Segments, chord: float, arc_fit: float,
                 repairs: Repairs) -> list[Contour]:
    lookup = _src_lookup(seg, chord)
    filled = shapely.make_valid(poly, method="structure")
    pieces = _contours_of(filled, lookup, chord, arc_fit)
    # linework that bounds no area (a spike out and back) is still in the drawing: cut it as drawn
    lines = [g for g in shapely.get_parts(shapely.make_valid(poly, method="linework"))
             if g.geom_type in ("LineString", "MultiLineString")]
    for g in lines:
        for ln in shapely.get_parts(g):
            rest = ln.difference(filled.boundary.buffer(chord)) if not filled.is_empty else ln
            for piece in shapely.get_parts(rest):
                c = shapely.get_coordinates(piece)
                if len(c) >= 2 and piece.length > chord:
                    s = Segments(c[:-1], c[1:], np.zeros(len(c) - 1), lookup(0.5 * (c[:-1] + c[1:])))
                    repairs.as_drawn.append(s)
    return pieces


def merge_overlapping(contours: list[Contour], sources: list[Source], chord: float, arc_fit: float,
                      repairs: Repairs, duplicate: float = 0.001) -> list[Contour]:
    """Coincident outlines (within ``duplicate`` + 2 chords) are cut once; parts whose contours overlap
    (neither inside the other: copies of a block laid over each other, a hole through its outline) become
    the outline of their union, each part's material being its outer contour less its holes."""
    n = len(contours)
    if n < 2:
        return contours
    polys = np.array([c.polygon for c in contours], dtype=object)
    areas = np.array([c.area for c in contours])
    a, b = STRtree(polys).query(polys, predicate="intersects")
    sel = a < b
    a, b = a[sel], b[sel]
    # outlines within a distance d of each other differ in area by at most d times their length
    near = np.abs(areas[a] - areas[b]) <= (duplicate + 2 * chord) * shapely.length(polys[a]) + 1e-9
    same = np.zeros(len(a), dtype=bool)
    if near.any():
        hd = shapely.hausdorff_distance(polys[a[near]], polys[b[near]])
        same[np.nonzero(near)[0]] = hd <= duplicate + 2 * chord
    drop = set(b[same].tolist())
    for i, j in zip(a[same].tolist(), b[same].tolist()):
        repairs.notes.append(f"coincident contours {_describe(contours[i], sources)} and "
                             f"{_describe(contours[j], sources)}: cut once")
    repairs.count += len(drop)
    if drop:
        contours = [c for k, c in enumerate(contours) if k not in drop]
        return merge_overlapping(contours, sources, chord, arc_fit, repairs, duplicate)
    cross = shapely.overlaps(polys[a], polys[b]) if len(a) else np.zeros(0, dtype=bool)
    a, b = a[cross], b[cross]
    if len(a) == 0:
        return contours
    slack = duplicate + 2 * chord  # chord polygons of curves that only touch may overlap by this much
    inside = np.zeros(len(a), dtype=bool)
    for x, y in ((a, b), (b, a)):
        ii, oo = _covering_pairs(polys, x, y, slack)
        inside |= np.isin(x * n + y, ii * n + oo)
    a, b = a[~inside], b[~inside]
    if len(a) == 0:
        return contours
    parts = nest(contours, slack)
    pa = np.array([c.part for c in contours])[a]
    pb = np.array([c.part for c in contours])[b]
    graph = coo_matrix((np.ones(len(a), dtype=np.int8), (pa, pb)), shape=(len(parts), len(parts)))
    _, label = connected_components(graph, directed=False)
    groups: dict[int, list[int]] = {}
    for k in np.unique(np.concatenate([pa, pb])).tolist():
        groups.setdefault(int(label[k]), []).append(k)
    merged: list[Contour] = []
    gone: set[int] = set()
    for members in groups.values():
        idx = [i for m in members for i in (parts[m].outer, *parts[m].holes)]
        material = [polys[parts[m].outer].difference(shapely.unary_union(polys[parts[m].holes]))
                    if parts[m].holes else polys[parts[m].outer] for m in members]
        union = shapely.make_valid(shapely.unary_union(material))
        pieces = _contours_of(union, _src_lookup(Segments.concat([contours[i].seg for i in idx]), chord),
                              chord, arc_fit)
        merged.extend(pieces)
        gone.update(idx)
        x0, y0, x1, y1 = shapely.bounds(union)
        repairs.count += 1
        repairs.notes.append(f"{len(idx)} overlapping contours of {len(members)} part(s) in ({x0:.3f}, {y0:.3f})"
                             f"..({x1:.3f}, {y1:.3f}) mm, first {_describe(contours[idx[0]], sources)}: cut as "
                             f"the outline of their union ({len(pieces)} contour(s))")
    return [c for k, c in enumerate(contours) if k not in gone] + merged


def _describe(c: Contour, sources: list[Source]) -> str:
    s = c.seg.start[0]
    return f"{sources[int(c.seg.src[0])].describe()} at ({s[0]:.3f}, {s[1]:.3f}) mm"


def _points_per_segment(seg: Segments, tol: float) -> np.ndarray:
    return points_per_segment(seg, tol)


def _covering_pairs(polys: np.ndarray, inner: np.ndarray, outer: np.ndarray, slack: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The candidate pairs where ``polys[inner]`` lies inside ``polys[outer]``, touching allowed.

    Cheaply: a point inside the inner contour must lie in the outer one (one vectorised test), then the
    whole contour must be covered (GEOS) — or covered by the outer one grown by ``slack`` mm, since
    both are chord polygons of curves that may touch (a square inscribed in its circle).
    """
    if len(inner) == 0:
        return inner, outer
    probe = shapely.get_coordinates(shapely.point_on_surface(polys))
    inside = shapely.intersects_xy(polys[outer], probe[inner, 0], probe[inner, 1])
    inner, outer = inner[inside], outer[inside]
    if len(inner) == 0:
        return inner, outer
    covered = shapely.covered_by(polys[inner], polys[outer])
    if slack > 0 and not covered.all():
        miss = np.nonzero(~covered)[0]
        covered[miss] = shapely.covered_by(polys[inner[miss]], shapely.buffer(polys[outer[miss]], slack))
    return inner[covered], outer[covered]


def nest(contours: list[Contour], slack: float = 0.02) -> list[Part]:
    """Set role/parent/depth/part of each contour by true containment; return the parts (outer + holes).

    The parent of a contour is the smallest contour that covers it (touching from inside counts);
    depth is the parent's depth + 1, so roles alternate down every branch whatever the order of the
    contours. Contours that cross each other are not nested (see :func:`merge_overlapping`); ``slack``
    (mm, about two chord tolerances) is how far a contained contour may stray over its container.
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
    inner, outer = _covering_pairs(polys, inner, outer, slack)
    parent = np.full(n, -1)
    if len(inner):
        o = np.lexsort((outer, areas[outer], inner))  # per inner, the smallest container first
        inner_s, outer_s = inner[o], outer[o]
        first = np.ones(len(inner_s), dtype=bool)
        first[1:] = inner_s[1:] != inner_s[:-1]
        parent[inner_s[first]] = outer_s[first]
    parts: list[Part] = []
    # a parent has a strictly larger area than its child: larger first means parents come first
    for i in np.lexsort((np.arange(n), -areas)).tolist():
        c = contours[i]
        c.parent = int(parent[i])
        c.depth = contours[c.parent].depth + 1 if c.parent >= 0 else 0
        if c.depth % 2 == 0:
            c.role = "outer"
            c.part = len(parts)
            parts.append(Part(i))
        else:
            c.role = "hole"
            c.part = contours[c.parent].part
            parts[c.part].holes.append(i)
    return parts


__all__ = ["Contour", "Part", "Repairs", "build_contours", "merge_overlapping", "nest"]
