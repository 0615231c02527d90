"""Lines and circular arcs as arrays: the one geometry the CAM stage works on.

A segment runs from ``start`` to ``end`` (mm, work XY) with a ``bulge``: 0 for a
straight line, otherwise ``tan(sweep / 4)`` of a circular arc, positive for a
counter-clockwise arc (the DXF LWPOLYLINE convention). Sweeps stay below 360 deg;
a full circle is two half arcs. Every function here is vectorised over numpy
arrays and free of I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Array = np.ndarray


@dataclass(frozen=True)
class Source:
    """Where a segment came from in the drawing: DXF handle, entity type, layer."""

    handle: str
    dxftype: str
    layer: str

    def describe(self) -> str:
        return f"{self.dxftype} #{self.handle} on layer '{self.layer}'"


@dataclass
class Segments:
    """N segments: ``start``/``end`` (N, 2) mm, ``bulge`` (N,), ``src`` (N,) index into a sources list."""

    start: Array
    end: Array
    bulge: Array
    src: Array

    def __len__(self) -> int:
        return int(self.bulge.shape[0])

    @staticmethod
    def empty() -> Segments:
        return Segments(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.int64))

    @staticmethod
    def concat(parts: list[Segments]) -> Segments:
        parts = [p for p in parts if len(p)]
        if not parts:
            return Segments.empty()
        return Segments(np.concatenate([p.start for p in parts]), np.concatenate([p.end for p in parts]),
                        np.concatenate([p.bulge for p in parts]), np.concatenate([p.src for p in parts]))

    def take(self, idx: Array) -> Segments:
        return Segments(self.start[idx], self.end[idx], self.bulge[idx], self.src[idx])

    def reversed(self) -> Segments:
        """The same path run backwards (order and direction)."""
        return Segments(self.end[::-1].copy(), self.start[::-1].copy(), -self.bulge[::-1], self.src[::-1].copy())

    def transformed(self, scale: float = 1.0, offset: tuple[float, float] = (0.0, 0.0)) -> Segments:
        off = np.asarray(offset, dtype=float)
        return Segments(self.start * scale + off, self.end * scale + off, self.bulge.copy(), self.src.copy())


def sweep(bulge: Array) -> Array:
    """Signed sweep angle, rad (positive counter-clockwise)."""
    return 4.0 * np.arctan(bulge)


def arc_geometry(start: Array, end: Array, bulge: Array) -> tuple[Array, Array]:
    """Centres (N, 2) mm and radii (N,) mm of arc segments (lines give inf radius, centre = midpoint)."""
    start = np.atleast_2d(start)
    end = np.atleast_2d(end)
    bulge = np.atleast_1d(np.asarray(bulge, dtype=float))
    chord = end - start
    d = np.hypot(chord[:, 0], chord[:, 1])
    mid = 0.5 * (start + end)
    is_arc = bulge != 0
    safe_b = np.where(is_arc, bulge, 1.0)
    normal = np.stack([-chord[:, 1], chord[:, 0]], axis=1)  # left of the chord, length d
    k = np.where(is_arc, (1.0 - safe_b**2) / (4.0 * safe_b), 0.0)
    centre = mid + normal * k[:, None]
    radius = np.where(is_arc, d * (1.0 + safe_b**2) / (4.0 * np.abs(safe_b)), np.inf)
    return centre, radius


def lengths(seg: Segments) -> Array:
    """Path length of each segment, mm."""
    chord = np.hypot(*(seg.end - seg.start).T)
    _, r = arc_geometry(seg.start, seg.end, seg.bulge)
    arc_len = np.where(seg.bulge != 0, np.abs(sweep(seg.bulge)) * np.where(np.isfinite(r), r, 0.0), chord)
    return arc_len


def point_at(start: Array, end: Array, bulge: float, frac: float) -> Array:
    """The point a fraction ``frac`` (0..1 of the length) along one segment, mm."""
    start = np.asarray(start, dtype=float)
    end = np.asarray(end, dtype=float)
    if bulge == 0:
        return start + (end - start) * frac
    c, _ = arc_geometry(start, end, np.array([bulge]))
    c = c[0]
    ang = sweep(np.array([bulge]))[0] * frac
    v = start - c
    ca, sa = np.cos(ang), np.sin(ang)
    return c + np.array([v[0] * ca - v[1] * sa, v[0] * sa + v[1] * ca])


def sample(start: Array, end: Array, bulge: float, n: int) -> Array:
    """``n + 1`` evenly spaced points (mm) along one segment, both ends included."""
    start = np.asarray(start, dtype=float)
    end = np.asarray(end, dtype=float)
    f = np.linspace(0.0, 1.0, n + 1)
    if bulge == 0:
        return start + (end - start) * f[:, None]
    chord = end - start
    k = (1.0 - bulge * bulge) / (4.0 * bulge)
    c = 0.5 * (start + end) + np.array([-chord[1], chord[0]]) * k
    ang = 4.0 * np.arctan(bulge) * f
    v = start - c
    ca, sa = np.cos(ang), np.sin(ang)
    return c + np.stack([v[0] * ca - v[1] * sa, v[0] * sa + v[1] * ca], axis=1)


def split_bulge(bulge: float, frac: float) -> tuple[float, float]:
    """Bulges of the two pieces of an arc split at ``frac`` of its sweep."""
    q = np.arctan(bulge)  # sweep / 4
    return float(np.tan(q * frac)), float(np.tan(q * (1.0 - frac)))


def tangent_at_start(start: Array, end: Array, bulge: float) -> Array:
    """Unit direction of travel at the start of one segment."""
    chord = np.asarray(end, float) - np.asarray(start, float)
    n = float(np.hypot(*chord))
    if n == 0:
        return np.array([1.0, 0.0])
    u = chord / n
    a = -2.0 * np.arctan(bulge)  # the chord turned back by half the sweep
    ca, sa = np.cos(a), np.sin(a)
    return np.array([u[0] * ca - u[1] * sa, u[0] * sa + u[1] * ca])


def tangent_at_end(start: Array, end: Array, bulge: float) -> Array:
    """Unit direction of travel at the end of one segment."""
    chord = np.asarray(end, float) - np.asarray(start, float)
    n = float(np.hypot(*chord))
    if n == 0:
        return np.array([1.0, 0.0])
    u = chord / n
    a = 2.0 * np.arctan(bulge)
    ca, sa = np.cos(a), np.sin(a)
    return np.array([u[0] * ca - u[1] * sa, u[0] * sa + u[1] * ca])


def points_per_segment(seg: Segments, tol: float) -> Array:
    """How many points :func:`flatten` makes of each segment (N,): 1 per line, chords within ``tol`` mm."""
    _, radius = arc_geometry(seg.start, seg.end, seg.bulge)
    sw = sweep(seg.bulge)
    r_safe = np.where(np.isfinite(radius), radius, 1.0)
    step = 2.0 * np.arccos(np.clip(1.0 - tol / np.maximum(r_safe, tol), -1.0, 1.0))
    n = np.where(seg.bulge != 0, np.ceil(np.abs(sw) / np.maximum(step, 1e-9)), 1).astype(np.int64)
    return np.clip(n, 1, 100000)


def flatten(seg: Segments, tol: float, include_end: bool = True) -> Array:
    """Points (M, 2) mm of a head-to-tail path, arcs replaced by chords within ``tol`` mm."""
    if len(seg) == 0:
        return np.zeros((0, 2))
    centre, radius = arc_geometry(seg.start, seg.end, seg.bulge)
    sw = sweep(seg.bulge)
    n = points_per_segment(seg, tol)
    total = int(n.sum())
    owner = np.repeat(np.arange(len(seg)), n)
    first = np.cumsum(n) - n
    k = np.arange(total) - first[owner]
    f = k / n[owner]
    v = seg.start[owner] - centre[owner]
    ang = sw[owner] * f
    ca, sa = np.cos(ang), np.sin(ang)
    arc_pts = centre[owner] + np.stack([v[:, 0] * ca - v[:, 1] * sa, v[:, 0] * sa + v[:, 1] * ca], axis=1)
    line_pts = seg.start[owner] + (seg.end[owner] - seg.start[owner]) * f[:, None]
    pts = np.where((seg.bulge[owner] != 0)[:, None], arc_pts, line_pts)
    if include_end:
        pts = np.vstack([pts, seg.end[-1:]])
    return pts


def bounds(seg: Segments) -> tuple[float, float, float, float]:
    """Exact (xmin, ymin, xmax, ymax) of segments including arc extremes, mm."""
    if len(seg) == 0:
        return (0.0, 0.0, 0.0, 0.0)
    pts = [seg.start, seg.end]
    arcs = seg.bulge != 0
    if arcs.any():
        s, e, b = seg.start[arcs], seg.end[arcs], seg.bulge[arcs]
        c, r = arc_geometry(s, e, b)
        a0 = np.arctan2(s[:, 1] - c[:, 1], s[:, 0] - c[:, 0])
        sw = sweep(b)
        for q in range(4):  # axis extremes at 0, 90, 180, 270 deg
            qa = q * np.pi / 2
            rel = np.where(sw > 0, (qa - a0) % (2 * np.pi), (a0 - qa) % (2 * np.pi))
            hit = rel <= np.abs(sw)
            p = c[hit] + r[hit, None] * np.array([np.cos(qa), np.sin(qa)])
            pts.append(p)
    allp = np.vstack(pts)
    return (float(allp[:, 0].min()), float(allp[:, 1].min()), float(allp[:, 0].max()), float(allp[:, 1].max()))


def signed_area(seg: Segments) -> float:
    """Signed area of a closed head-to-tail path, mm^2 (positive counter-clockwise), arcs exact."""
    if len(seg) == 0:
        return 0.0
    s, e = seg.start, seg.end
    poly = 0.5 * float(np.sum(s[:, 0] * e[:, 1] - e[:, 0] * s[:, 1]))
    arcs = seg.bulge != 0
    if arcs.any():
        _, r = arc_geometry(s[arcs], e[arcs], seg.bulge[arcs])
        th = sweep(seg.bulge[arcs])
        poly += float(np.sum(0.5 * r**2 * (th - np.sin(th))))  # circular segments, signed with the sweep
    return poly


def signed_areas(seg: Segments, owner: Array, count: int) -> Array:
    """Signed areas (count,) mm^2 of many closed paths stored back to back; ``owner`` (N,) path index."""
    s, e = seg.start, seg.end
    term = 0.5 * (s[:, 0] * e[:, 1] - e[:, 0] * s[:, 1])
    arcs = seg.bulge != 0
    if arcs.any():
        _, r = arc_geometry(s[arcs], e[arcs], seg.bulge[arcs])
        th = sweep(seg.bulge[arcs])
        term = term.copy()
        term[arcs] += 0.5 * r**2 * (th - np.sin(th))
    return np.bincount(owner, term, minlength=count)


def distance_to_segments(points: Array, seg: Segments) -> Array:
    """Distance (P,) mm from each point to the nearest of the segments (arcs exact)."""
    points = np.atleast_2d(points)
    best = np.full(points.shape[0], np.inf)
    lines = seg.bulge == 0
    if lines.any():
        s, e = seg.start[lines], seg.end[lines]
        d = e - s
        ll = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
        for i0 in range(0, s.shape[0], 2048):
            ss, dd, l2 = s[i0:i0 + 2048], d[i0:i0 + 2048], ll[i0:i0 + 2048]
            rel = points[:, None, :] - ss[None, :, :]
            t = np.clip(np.einsum("pij,ij->pi", rel, dd) / l2, 0.0, 1.0)
            q = rel - t[..., None] * dd[None]
            best = np.minimum(best, np.sqrt(np.einsum("pij,pij->pi", q, q)).min(axis=1))
    arcs = ~lines
    if arcs.any():
        s, e, b = seg.start[arcs], seg.end[arcs], seg.bulge[arcs]
        c, r = arc_geometry(s, e, b)
        a0 = np.arctan2(s[:, 1] - c[:, 1], s[:, 0] - c[:, 0])
        sw = sweep(b)
        rel = points[:, None, :] - c[None]
        dist_c = np.hypot(rel[..., 0], rel[..., 1])
        ang = np.arctan2(rel[..., 1], rel[..., 0])
        along = np.where(sw[None] > 0, (ang - a0[None]) % (2 * np.pi), (a0[None] - ang) % (2 * np.pi))
        on = along <= np.abs(sw)[None]
        d_arc = np.abs(dist_c - r[None])
        d_s = np.hypot(*(points[:, None, :] - s[None]).transpose(2, 0, 1))
        d_e = np.hypot(*(points[:, None, :] - e[None]).transpose(2, 0, 1))
        d = np.where(on, d_arc, np.minimum(d_s, d_e))
        best = np.minimum(best, d.min(axis=1))
    return best


def circle(centre: tuple[float, float], radius: float, src: int, ccw: bool = True) -> Segments:
    """A full circle as two half arcs starting at angle 0."""
    cx, cy = centre
    p0 = np.array([cx + radius, cy])
    p1 = np.array([cx - radius, cy])
    b = 1.0 if ccw else -1.0
    return Segments(np.array([p0, p1]), np.array([p1, p0]), np.array([b, b]), np.array([src, src]))


__all__ = ["Source", "Segments", "sweep", "sample", "arc_geometry", "lengths", "point_at", "split_bulge",
           "tangent_at_start", "tangent_at_end", "flatten", "points_per_segment", "bounds", "signed_area", "signed_areas", "distance_to_segments",
           "circle"]
