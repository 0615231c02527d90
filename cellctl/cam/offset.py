"""Exact offsets of closed line/arc contours (mm, rad), many contours at once.

Each segment is moved sideways by the offset distance: a line stays a line, an arc stays an arc
about the same centre (radius +- distance, same sweep). Where consecutive segments leave a gap
(an outside corner) a join arc of radius = distance about the original corner vertex closes it;
where they overlap (an inside corner) both are trimmed at their exact intersection. This is the
boundary of the Minkowski sum (outer) or difference (hole) with a disc, as long as nothing beyond
neighbouring segments interacts: a contour for which a segment collapses (an arc of smaller radius
than the offset, a segment eaten by its trims) or whose offset crosses itself is reported as not
done, for the caller to offset another way (GEOS buffer).
"""

from __future__ import annotations

import numpy as np
import shapely

from cellctl.cam.segments import Segments, arc_geometry, flatten, points_per_segment, sweep

_SMOOTH = 1e-7     # mm: outside corners whose gap is below this are closed by moving the ends together
_TINY = 1e-7       # mm: output segments shorter than this are dropped
_EPS = 1e-6        # mm: how far a trimmed end may lie beyond its segment's untrimmed end


def _rot(v: np.ndarray, ang: np.ndarray) -> np.ndarray:
    ca, sa = np.cos(ang), np.sin(ang)
    return np.stack([v[:, 0] * ca - v[:, 1] * sa, v[:, 0] * sa + v[:, 1] * ca], axis=1)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.hypot(v[:, 0], v[:, 1]), 1e-300)[:, None]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]


def _nearest(p1: np.ndarray, p2: np.ndarray, ref: np.ndarray) -> np.ndarray:
    d1 = np.hypot(*(p1 - ref).T)
    d2 = np.hypot(*(p2 - ref).T)
    return np.where((d1 <= d2)[:, None], p1, p2)


def _line_circle(p: np.ndarray, u: np.ndarray, c: np.ndarray, r: np.ndarray, ref: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Intersections of lines p + t u (unit u) with circles (c, r) nearest ``ref``, and which exist."""
    f = p - c
    b = _dot(f, u)
    disc = b * b - (_dot(f, f) - r * r)
    ok = disc >= -1e-12 * np.maximum(r * r, 1.0)
    sq = np.sqrt(np.maximum(disc, 0.0))
    x1 = p + (-b - sq)[:, None] * u
    x2 = p + (-b + sq)[:, None] * u
    return _nearest(x1, x2, ref), ok


def _circle_circle(c1: np.ndarray, r1: np.ndarray, c2: np.ndarray, r2: np.ndarray, ref: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Intersections of two circles nearest ``ref``, and which exist (not concentric, not apart)."""
    v = c2 - c1
    d = np.hypot(v[:, 0], v[:, 1])
    ok = d > 1e-12
    ds = np.where(ok, d, 1.0)
    a = (r1 * r1 - r2 * r2 + ds * ds) / (2 * ds)
    h2 = r1 * r1 - a * a
    ok &= h2 >= -1e-12 * np.maximum(r1 * r1, 1.0)
    h = np.sqrt(np.maximum(h2, 0.0))
    e = v / ds[:, None]
    m = c1 + a[:, None] * e
    n = np.stack([-e[:, 1], e[:, 0]], axis=1)
    return _nearest(m + h[:, None] * n, m - h[:, None] * n, ref), ok


def _intersect(kind1: np.ndarray, p1: np.ndarray, u1: np.ndarray, c1: np.ndarray, r1: np.ndarray,
               kind2: np.ndarray, p2: np.ndarray, u2: np.ndarray, c2: np.ndarray, r2: np.ndarray,
               ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Intersection nearest ``ref`` of primitive pairs (kind True = arc: centre c, radius r; False =
    line through p along unit u), and which pairs have one."""
    n = len(ref)
    out = np.array(ref, dtype=float, copy=True)
    ok = np.zeros(n, dtype=bool)
    ll = ~kind1 & ~kind2
    if ll.any():
        den = _cross(u1[ll], u2[ll])
        good = np.abs(den) > 1e-12
        t = _cross(p2[ll] - p1[ll], u2[ll]) / np.where(good, den, 1.0)
        out[ll] = p1[ll] + t[:, None] * u1[ll]
        ok[ll] = good
    for line_first in (True, False):
        sel = (~kind1 & kind2) if line_first else (kind1 & ~kind2)
        if sel.any():
            p, u = (p1, u1) if line_first else (p2, u2)
            c, r = (c2, r2) if line_first else (c1, r1)
            x, good = _line_circle(p[sel], u[sel], c[sel], r[sel], ref[sel])
            out[sel], ok[sel] = x, good
    aa = kind1 & kind2
    if aa.any():
        x, good = _circle_circle(c1[aa], r1[aa], c2[aa], r2[aa], ref[aa])
        out[aa], ok[aa] = x, good
    return out, ok


def _signed_turn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.arctan2(_cross(a, b), _dot(a, b))


def _trimmed(is_arc: np.ndarray, os_: np.ndarray, oe: np.ndarray, new_s: np.ndarray, new_e: np.ndarray,
             centre: np.ndarray, new_r: np.ndarray, b: np.ndarray, reach_s: np.ndarray, reach_e: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """Which trimmed segments are still whole (kept their direction, grew at most ``reach`` mm past
    their untrimmed ends), and the bulges of the trimmed arcs."""
    n = len(b)
    whole = np.ones(n, dtype=bool)
    new_b = b.copy()
    line = ~is_arc
    if line.any():
        v0 = oe[line] - os_[line]
        v1 = new_e[line] - new_s[line]
        span = np.maximum(np.hypot(v0[:, 0], v0[:, 1]), 1e-300)
        a0 = _dot(new_s[line] - os_[line], v0) / span   # mm along the untrimmed offset line
        a1 = _dot(new_e[line] - os_[line], v0) / span
        whole[line] = (_dot(v1, v0) >= 0) & (a0 >= -reach_s[line]) & (a1 <= span + reach_e[line])
    a = np.nonzero(is_arc)[0]
    if len(a):
        c = centre[a]
        sw = sweep(b[a])
        sgn = np.sign(sw)
        ang0 = np.arctan2(*(os_[a] - c).T[::-1])
        angs = np.arctan2(*(new_s[a] - c).T[::-1])
        ange = np.arctan2(*(new_e[a] - c).T[::-1])
        lead = (sgn * (angs - ang0) + np.pi) % (2 * np.pi) - np.pi      # how far the start moved on
        run = (sgn * (ange - angs)) % (2 * np.pi)                        # what is left of the sweep
        run = np.where(run > 2 * np.pi - 1e-9, 0.0, run)
        r = new_r[a]
        whole[a] = (lead * r >= -reach_s[a]) & ((lead + run - np.abs(sw)) * r <= reach_s[a] + reach_e[a])
        new_b[a] = np.tan(sgn * run / 4.0)
    return whole, new_b


def merge_collinear(seg: Segments, owner: np.ndarray, tol: float = 1e-6) -> tuple[Segments, np.ndarray]:
    """Runs of lines that continue one another (the vertex between them within ``tol`` mm of the
    run's chord) as one line each, inside every ring (rings contiguous in ``owner``, not merged across
    a ring's first vertex); segments shorter than ``tol`` mm left out (their ends are one point)."""
    real = np.hypot(*(seg.end - seg.start).T) > tol      # a segment of no length has no direction
    if not real.all():
        seg, owner = seg.take(np.nonzero(real)[0]), owner[real]
    n = len(seg)
    if n < 2:
        return seg, owner
    line = seg.bulge == 0
    same_ring = owner[1:] == owner[:-1]
    both = line[1:] & line[:-1] & same_ring
    # the vertex seg.start[k] (k >= 1) off the chord from seg.start[k - 1] to seg.end[k]
    a, v, c = seg.start[:-1], seg.start[1:], seg.end[1:]
    ch = c - a
    ln = np.hypot(ch[:, 0], ch[:, 1])
    off = np.abs(_cross(ch, v - a)) / np.maximum(ln, 1e-300)
    ahead = _dot(v - a, ch) > 0
    cont = np.r_[False, both & (off <= tol) & ahead & (_dot(c - v, ch) > 0)]
    if not cont.any():
        return seg, owner
    head = np.nonzero(~cont)[0]                      # first segment of each run
    tail = np.r_[head[1:], n] - 1                     # its last
    return Segments(seg.start[head], seg.end[tail], seg.bulge[head], seg.src[head]), owner[head]


def offset_rings(seg: Segments, owner: np.ndarray, count: int, dist: np.ndarray, miter: float = 2e-4,
                 rounds: int = 64) -> tuple[Segments, np.ndarray, np.ndarray]:
    """Offset ``count`` closed head-to-tail rings stored back to back (``owner`` (N,) ring of each
    segment, rings contiguous and in order) by ``dist`` (count,) mm, positive to the right of travel.

    A shallow outside corner between two lines, where extending them to their intersection strays
    at most ``miter`` mm from the join arc (the output resolution), is mitred: a densely sampled
    curve keeps one block per drawn segment; between arcs such a gap is closed at its middle. A
    segment eaten by the trims of two inside corners is dropped and its neighbours trimmed against
    each other instead (up to ``rounds`` times in a row).

    Returns the offset segments, the ring of each, and ``done`` (count,): False where the ring could
    not be offset this way (its segments are then left out of the result).
    """
    n = len(seg)
    done = np.ones(count, dtype=bool)
    if n == 0:
        return Segments.empty(), np.zeros(0, dtype=np.int64), done
    s, e, b = seg.start, seg.end, seg.bulge
    d = dist[owner]
    is_arc = b != 0
    chord = _unit(e - s)
    t_s = _rot(chord, -2.0 * np.arctan(b))           # travel direction at the start
    t_e = _rot(chord, 2.0 * np.arctan(b))            # and at the end
    centre, radius = arc_geometry(s, e, b)
    new_r = np.where(is_arc, radius + d * np.sign(b), np.inf)
    collapse = is_arc & ~(new_r > 1e-6)
    os_ = s + d[:, None] * np.stack([t_s[:, 1], -t_s[:, 0]], axis=1)
    oe = e + d[:, None] * np.stack([t_e[:, 1], -t_e[:, 0]], axis=1)
    # the next / previous segment of each one, cyclic inside its ring
    first = np.r_[0, np.nonzero(np.diff(owner))[0] + 1]
    last = np.r_[first[1:], n] - 1
    nxt = np.arange(1, n + 1)
    nxt[last] = first
    prv = np.empty(n, dtype=np.int64)
    prv[nxt] = np.arange(n)
    # the vertex after each segment: smooth, a join arc (outside), or a trim (inside, or mitred)
    theta = _signed_turn(t_e, t_s[nxt])
    gap = np.hypot(*(oe - os_[nxt]).T)
    half = np.abs(theta) / 2
    outside = d * theta > 0
    lines = ~is_arc & ~is_arc[nxt]
    mitred = outside & lines & (np.abs(d) * (1.0 / np.maximum(np.cos(half), 1e-300) - 1.0) <= miter)
    smooth = (gap <= _SMOOTH) | (outside & ~lines & (gap <= 2 * miter))
    join = outside & ~mitred & ~smooth
    trim = ~smooth & ~join
    bad = collapse | (np.abs(theta) > np.pi - 1e-9)
    reach = np.where(mitred, np.abs(d) * np.tan(np.minimum(half, 1.5)), np.where(smooth, gap / 2, 0.0)) + _EPS
    reach_e, reach_s = reach.copy(), np.empty(n)
    reach_s[nxt] = reach
    new_s, new_e = os_.copy(), oe.copy()
    mid = 0.5 * (oe[smooth] + os_[nxt][smooth])
    new_e[smooth] = mid
    new_s[nxt[smooth]] = mid
    alive = np.ones(n, dtype=bool)
    todo = np.nonzero(trim)[0]              # vertices (by the segment before them) to intersect
    ref = 0.5 * (oe[todo] + os_[nxt[todo]])
    for _ in range(rounds):
        if len(todo):
            j = nxt[todo]
            x, ok = _intersect(is_arc[todo], oe[todo], t_e[todo], centre[todo], new_r[todo],
                               is_arc[j], os_[j], t_s[j], centre[j], new_r[j], ref)
            new_e[todo] = x
            new_s[j] = x
            bad[todo] |= ~ok
        whole, new_b = _trimmed(is_arc, os_, oe, new_s, new_e, centre, new_r, b, reach_s, reach_e)
        eaten = alive & ~whole & ~collapse
        # an eaten segment between two inside corners goes; its neighbours meet (one of a run per round)
        inner = trim & ~mitred
        drop = eaten & inner & inner[prv] & ~eaten[prv] & (nxt != prv) & (nxt[nxt] != prv)
        if not drop.any():
            break
        k = np.nonzero(drop)[0]
        p, q = prv[k], nxt[k]
        ref = 0.5 * (new_s[k] + new_e[k])
        alive[k] = False
        nxt[p], prv[q] = q, p
        todo = p
    bad |= alive & ~whole & ~collapse
    done[np.unique(owner[bad])] = False
    # assemble: each segment, then its outside corner's join arc (centre = the original vertex)
    js = np.nonzero(join & alive)[0]
    jb = np.tan(theta[js] / 4.0)
    start = np.concatenate([new_s, oe[js]])
    end = np.concatenate([new_e, os_[nxt[js]]])
    bulge = np.concatenate([new_b, jb])
    src = np.concatenate([seg.src, seg.src[js]])
    ring = np.concatenate([owner, owner[js]])
    key = np.concatenate([2 * np.arange(n), 2 * js + 1])
    live = np.concatenate([alive, np.ones(len(js), dtype=bool)])
    order = np.argsort(key, kind="stable")
    keep = live[order] & done[ring[order]] & (np.hypot(*(end[order] - start[order]).T) > _TINY)
    order = order[keep]
    return Segments(start[order], end[order], bulge[order], src[order]), ring[order], done


def rings_valid(seg: Segments, owner: np.ndarray, count: int, chord: float
                ) -> tuple[np.ndarray, np.ndarray, list[shapely.Polygon | None]]:
    """Chord polygons (within ``chord`` mm) of rings stored back to back, whether each is a simple
    ring, and its area (mm^2, chord polygon)."""
    valid = np.zeros(count, dtype=bool)
    area = np.zeros(count)
    polys: list[shapely.Polygon | None] = [None] * count
    if len(seg) == 0:
        return valid, area, polys
    pts = flatten(seg, chord, include_end=False)
    pt_owner = np.repeat(owner, points_per_segment(seg, chord))
    present, n_pts = np.unique(pt_owner, return_counts=True)
    sel = present[n_pts >= 3]
    keep = np.isin(pt_owner, sel)
    if not keep.any():
        return valid, area, polys
    rings = shapely.linearrings(pts[keep], indices=np.searchsorted(sel, pt_owner[keep]))
    pg = shapely.polygons(rings)
    valid[sel] = shapely.is_valid(pg)
    area[sel] = shapely.area(pg)
    for k, p in zip(sel.tolist(), pg):
        polys[k] = p
    return valid, area, polys


__all__ = ["offset_rings", "rings_valid"]
