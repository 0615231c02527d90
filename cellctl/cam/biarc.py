"""Curves to lines and arcs within a tolerance (mm).

* :func:`fit_curve` replaces a smooth parametric curve (spline, ellipse) by
  biarcs — pairs of tangent arcs meeting at a joint — subdividing until every
  sample of the curve lies within ``tol`` of the arcs, else by chords.
* :func:`fit_polyline` recovers lines and arcs from a dense polyline (the output of
  an offset), so compensated arcs still come out as G2/G3.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from cellctl.cam.segments import Segments, distance_to_segments

Curve = Callable[[np.ndarray], np.ndarray]  # parameters (M,) -> points (M, 2) mm

_SAMPLES = 33
_MARGIN = 0.8  # fit to 80 % of the tolerance: the curve between samples may stray a little further
_MAX_DEPTH = 8
_MAX_QUARTER = np.tan(np.pi / 8)  # each biarc half sweeps at most 90 deg


def _unit(v: np.ndarray) -> np.ndarray | None:
    n = float(np.hypot(v[0], v[1]))
    return None if n < 1e-12 else v / n


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _bulge_from_tangent(p: np.ndarray, tangent: np.ndarray, q: np.ndarray) -> float:
    """Bulge of the arc leaving ``p`` along ``tangent`` and ending at ``q``."""
    chord = q - p
    phi = np.arctan2(_cross(tangent, chord), float(np.dot(tangent, chord)))
    # the chord is the tangent turned on by half the sweep: sweep = 2 * phi, bulge = tan(sweep / 4)
    return float(np.tan(phi / 2.0))


def biarc(p0: np.ndarray, t0: np.ndarray, p1: np.ndarray, t1: np.ndarray) -> Segments | None:
    """Two arcs from ``p0`` (unit tangent ``t0``) to ``p1`` (unit tangent ``t1``), equal tangent lengths."""
    v = p1 - p0
    t = t0 + t1
    a = 2.0 * (float(np.dot(t0, t1)) - 1.0)
    b = -2.0 * float(np.dot(v, t))
    c = float(np.dot(v, v))
    if c < 1e-18:
        return None
    if abs(a) < 1e-12:
        if abs(b) < 1e-12:
            return None
        d = -c / b
    else:
        disc = b * b - 4 * a * c
        if disc < 0:
            return None
        roots = [(-b + np.sqrt(disc)) / (2 * a), (-b - np.sqrt(disc)) / (2 * a)]
        pos = [r for r in roots if r > 0]
        if not pos:
            return None
        d = min(pos)
    if d <= 0:
        return None
    joint = 0.5 * ((p0 + d * t0) + (p1 - d * t1))
    b0 = _bulge_from_tangent(p0, t0, joint)
    # second arc ends at p1 with tangent t1: run it backwards from p1 along -t1
    b1 = -_bulge_from_tangent(p1, -t1, joint)
    if abs(b0) > _MAX_QUARTER or abs(b1) > _MAX_QUARTER:
        return None
    return Segments(np.array([p0, joint]), np.array([joint, p1]), np.array([b0, b1]), np.zeros(2, dtype=np.int64))


def _tangent(fn: Curve, t: float, span: float, forward: bool) -> np.ndarray | None:
    h = span * 1e-5
    if forward:
        pts = fn(np.array([t, t + h]))
    else:
        pts = fn(np.array([t - h, t]))
    return _unit(pts[1] - pts[0])


def _chords(fn: Curve, t0: float, t1: float, tol: float, depth: int = 0) -> list[float]:
    """Parameters (excluding t0) of a chord polyline within ``tol`` of the curve."""
    ts = np.linspace(t0, t1, 9)
    pts = fn(ts)
    a, b = pts[0], pts[-1]
    d = b - a
    n = float(np.hypot(*d))
    if n < 1e-12:
        dev = float(np.max(np.hypot(*(pts - a).T)))
    else:
        dev = float(np.max(np.abs((pts[:, 0] - a[0]) * d[1] - (pts[:, 1] - a[1]) * d[0]) / n))
    if dev <= tol or depth >= 20:
        return [t1]
    tm = 0.5 * (t0 + t1)
    return _chords(fn, t0, tm, tol, depth + 1) + _chords(fn, tm, t1, tol, depth + 1)


def fit_curve(fn: Curve, t0: float, t1: float, tol: float, src: int = 0) -> Segments:
    """Biarcs (else chords) within ``tol`` mm of the smooth curve ``fn`` over ``[t0, t1]``."""
    out_s: list[np.ndarray] = []
    out_e: list[np.ndarray] = []
    out_b: list[float] = []
    stack = [(t0, t1, 0)]  # left to right: the right half is pushed first
    while stack:
        a, b, depth = stack.pop()
        span = b - a
        pa, pb = fn(np.array([a, b]))
        ok = False
        ta = _tangent(fn, a, span, True)
        tb = _tangent(fn, b, span, False)
        if ta is not None and tb is not None:
            arcs = biarc(pa, ta, pb, tb)
            if arcs is not None:
                samples = fn(np.linspace(a, b, _SAMPLES)[1:-1])
                if float(np.max(distance_to_segments(samples, arcs))) <= _MARGIN * tol:
                    out_s.extend(arcs.start)
                    out_e.extend(arcs.end)
                    out_b.extend(arcs.bulge.tolist())
                    ok = True
        if ok:
            continue
        if depth < _MAX_DEPTH and span > 1e-9:
            m = 0.5 * (a + b)
            stack.append((m, b, depth + 1))
            stack.append((a, m, depth + 1))
            continue
        prev_p = pa
        for t in _chords(fn, a, b, tol):
            p = fn(np.array([t]))[0]
            out_s.append(prev_p)
            out_e.append(p)
            out_b.append(0.0)
            prev_p = p
    if not out_b:
        return Segments.empty()
    seg = Segments(np.array(out_s), np.array(out_e), np.array(out_b), np.full(len(out_b), src, dtype=np.int64))
    keep = np.hypot(*(seg.end - seg.start).T) > 1e-9
    return seg.take(np.nonzero(keep)[0])


def _circle3(a: np.ndarray, m: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Circle through three points: centre, radius (None when collinear)."""
    d = 2.0 * (a[0] * (m[1] - b[1]) + m[0] * (b[1] - a[1]) + b[0] * (a[1] - m[1]))
    if abs(d) < 1e-12:
        return None
    a2, m2, b2 = a @ a, m @ m, b @ b
    ux = (a2 * (m[1] - b[1]) + m2 * (b[1] - a[1]) + b2 * (a[1] - m[1])) / d
    uy = (a2 * (b[0] - m[0]) + m2 * (a[0] - b[0]) + b2 * (m[0] - a[0])) / d
    c = np.array([ux, uy])
    return c, float(np.hypot(*(a - c)))


def _try_fit(pts: np.ndarray, i: int, j: int, tol: float, mid_tol: float) -> float | None:
    """Bulge of a line/arc through pts[i..j] (0.0 for a line), or None.

    Vertices must lie within ``tol`` and edge midpoints within ``mid_tol`` (the polyline's own chord error).
    """
    a, b = pts[i], pts[j]
    inner = pts[i + 1:j]
    mids = 0.5 * (pts[i:j] + pts[i + 1:j + 1])
    d = b - a
    n = float(np.hypot(*d))
    if n < 1e-12:
        return None
    dev_in = np.abs((inner[:, 0] - a[0]) * d[1] - (inner[:, 1] - a[1]) * d[0]) / n
    dev_mid = np.abs((mids[:, 0] - a[0]) * d[1] - (mids[:, 1] - a[1]) * d[0]) / n
    if float(dev_in.max(initial=0.0)) <= tol and float(dev_mid.max(initial=0.0)) <= tol:
        return 0.0
    if j - i < 2:
        return None
    m = pts[(i + j) // 2]
    cr = _circle3(a, m, b)
    if cr is None:
        return None
    c, r = cr
    if float(np.max(np.abs(np.hypot(*(inner - c).T) - r), initial=0.0)) > tol:
        return None
    if float(np.max(np.abs(np.hypot(*(mids - c).T) - r))) > mid_tol:
        return None
    # sweep: consistent turning through the points
    ang = np.unwrap(np.arctan2(pts[i:j + 1, 1] - c[1], pts[i:j + 1, 0] - c[0]))
    steps = np.diff(ang)
    if not (np.all(steps > 0) or np.all(steps < 0)):
        return None
    sw = float(ang[-1] - ang[0])
    if abs(sw) >= np.pi * 1.5:
        return None
    return float(np.tan(sw / 4.0))


def fit_polyline(pts: np.ndarray, tol: float, src: int = 0, mid_tol: float | None = None) -> Segments:
    """Lines and arcs within ``tol`` mm of the vertices of polyline ``pts`` (M, 2), same start and end.

    ``mid_tol`` (default ``tol``) bounds the distance of edge midpoints: pass tol + the polyline's chord error.
    """
    mid_tol = tol if mid_tol is None else mid_tol
    pts = np.asarray(pts, dtype=float)
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.hypot(*np.diff(pts, axis=0).T) > 1e-9
    pts = pts[keep]
    n = len(pts)
    out_s, out_e, out_b = [], [], []
    i = 0
    while i < n - 1:
        best_j, best_b = i + 1, 0.0
        step = 1
        lo = i + 1
        # exponential then binary search for the furthest j that still fits
        hi = None
        while True:
            j = min(i + step, n - 1)
            bl = _try_fit(pts, i, j, tol, mid_tol)
            if bl is None:
                hi = j
                break
            best_j, best_b, lo = j, bl, j
            if j == n - 1:
                break
            step *= 2
        if hi is not None:
            while hi - lo > 1:
                mid = (lo + hi) // 2
                bl = _try_fit(pts, i, mid, tol, mid_tol)
                if bl is None:
                    hi = mid
                else:
                    best_j, best_b, lo = mid, bl, mid
        out_s.append(pts[i])
        out_e.append(pts[best_j])
        out_b.append(best_b)
        i = best_j
    if not out_b:
        return Segments.empty()
    return Segments(np.array(out_s), np.array(out_e), np.array(out_b), np.full(len(out_b), src, dtype=np.int64))


__all__ = ["biarc", "fit_curve", "fit_polyline"]
