"""Many B-splines to biarcs at once, within a chord tolerance (lengths in the drawing's units).

The recursive one-biarc-at-a-time fit of :func:`cellctl.cam.biarc.fit_curve` costs a few hundred
Python calls per biarc; an artwork trace of a thousand splines needs a hundred thousand biarcs. Here
every pending parameter interval of every spline is one row of a numpy array: each level of the
subdivision evaluates all splines (a vectorised de Boor over the rows, rational splines through
homogeneous coordinates), builds all biarcs, measures all samples against their own two arcs, and
splits only the intervals that missed. Same acceptance rule as ``fit_curve``: 31 samples per
interval within 80 % of the tolerance, each arc sweeping at most 90 deg; chords where no biarc fits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cellctl.cam.segments import Segments, arc_geometry

_SAMPLES = 33          # per interval, both ends included (31 inside are checked)
_MARGIN = 0.8
_MAX_DEPTH = 12        # bisections below a knot interval
_CHORD_DEPTH = 20
_MAX_QUARTER = np.tan(np.pi / 8)


@dataclass
class SplineJob:
    """One smooth span [t0, t1] of a B-spline: knots, control points (n, 2), weights (n,), degree."""

    knots: np.ndarray
    ctrl: np.ndarray
    weights: np.ndarray
    degree: int
    t0: float
    t1: float
    src: int


class _Splines:
    """Every job's (rational) B-spline in flat arrays, evaluated by a vectorised de Boor over rows.

    Each row of a batch names its job and the knot span ``i`` it lies in (an interval never leaves
    the knot interval it started from), so no search is needed: the p + 1 control points of the
    span are gathered and blended in homogeneous coordinates, and the derivative comes from the
    last two points before the final blend.
    """

    def __init__(self, jobs: list[SplineJob]) -> None:
        self.deg = np.array([j.degree for j in jobs], dtype=np.int64)
        self.koff = np.concatenate([[0], np.cumsum([len(j.knots) for j in jobs])[:-1]]).astype(np.int64)
        self.coff = np.concatenate([[0], np.cumsum([len(j.ctrl) for j in jobs])[:-1]]).astype(np.int64)
        self.knots = np.concatenate([j.knots for j in jobs]).astype(float)
        self.h = np.concatenate([np.column_stack([j.ctrl * j.weights[:, None], j.weights]) for j in jobs])

    def eval(self, job: np.ndarray, span: np.ndarray, t: np.ndarray, deriv: bool = False
             ) -> tuple[np.ndarray, np.ndarray]:
        """Points (M, K, 2) at params ``t`` (M, K) and, with ``deriv``, tangent directions (M, K, 2)."""
        pts = np.empty((*t.shape, 2))
        tan = np.zeros((*t.shape, 2))
        deg = self.deg[job]
        for p in np.unique(deg).tolist():
            rows = np.flatnonzero(deg == p)
            for lo in range(0, len(rows), 4096):
                r = rows[lo:lo + 4096]
                pts[r], dd = self._de_boor(p, job[r], span[r], t[r], deriv)
                if deriv:
                    tan[r] = dd
        return pts, tan

    def _de_boor(self, p: int, job: np.ndarray, i: np.ndarray, t: np.ndarray, deriv: bool
                 ) -> tuple[np.ndarray, np.ndarray]:
        kb = self.koff[job] + i            # global index of knot i of each row
        cb = self.coff[job] + i - p        # global index of the span's first control point
        d = [np.repeat(self.h[cb + r][:, None, :], t.shape[1], axis=1) for r in range(p + 1)]
        tt = t[..., None]
        der = None
        for lev in range(1, p + 1):
            if lev == p and deriv:        # the two points left blend to the point; their difference is the slope
                der = d[p] - d[p - 1]
            for j in range(p, lev - 1, -1):
                k0 = self.knots[kb - p + j][:, None, None]
                k1 = self.knots[kb + 1 + j - lev][:, None, None]
                alpha = (tt - k0) / np.where(k1 > k0, k1 - k0, 1.0)
                d[j] = d[j - 1] + alpha * (d[j] - d[j - 1])
        hp = d[p]
        pts = hp[..., :2] / hp[..., 2:3]
        if der is None:                   # no slope asked for, or degree 0
            return pts, np.zeros_like(pts)
        # d/dt (x, y) of the rational curve, up to a positive factor: N' w - N w'
        return pts, der[..., :2] * hp[..., 2:3] - hp[..., :2] * der[..., 2:3]


def _unit(v: np.ndarray, tiny: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    n = np.hypot(v[..., 0], v[..., 1])
    ok = n > tiny
    return v / np.where(ok, n, 1.0)[..., None], ok


def _biarcs(p0, t0, p1, t1):  # type: ignore[no-untyped-def]
    """Vectorised :func:`cellctl.cam.biarc.biarc`: joints (M, 2), bulges (M,), (M,), valid (M,)."""
    v = p1 - p0
    t = t0 + t1
    a = 2.0 * (np.einsum("ij,ij->i", t0, t1) - 1.0)
    b = -2.0 * np.einsum("ij,ij->i", v, t)
    c = np.einsum("ij,ij->i", v, v)
    lin = np.abs(a) < 1e-12
    disc = b * b - 4 * a * c
    sq = np.sqrt(np.maximum(disc, 0.0))
    safe_a = np.where(lin, 1.0, 2 * a)
    r1, r2 = (-b + sq) / safe_a, (-b - sq) / safe_a
    big = 1e300
    d_quad = np.minimum(np.where(r1 > 0, r1, big), np.where(r2 > 0, r2, big))
    d_lin = np.where(np.abs(b) > 1e-12, -c / np.where(np.abs(b) > 1e-12, b, 1.0), -1.0)
    d = np.where(lin, d_lin, d_quad)
    ok = (c >= 1e-18) & (d > 0) & (d < big) & (lin | (disc >= 0))
    d = np.where(ok, d, 0.0)
    joint = 0.5 * ((p0 + d[:, None] * t0) + (p1 - d[:, None] * t1))
    b0 = _straight(_bulge_from_tangent(p0, t0, joint), p0, joint)
    b1 = _straight(-_bulge_from_tangent(p1, -t1, joint), joint, p1)
    ok &= (np.abs(b0) <= _MAX_QUARTER) & (np.abs(b1) <= _MAX_QUARTER)
    ok &= np.hypot(*(joint - p0).T) > 1e-12
    ok &= np.hypot(*(p1 - joint).T) > 1e-12
    return joint, b0, b1, ok


def _straight(bulge: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Bulge 0 where the arc's sagitta is below 1e-7 (a radius beyond float precision: a line)."""
    return np.where(np.abs(bulge) * np.hypot(*(q - p).T) < 2e-7, 0.0, bulge)


def _bulge_from_tangent(p: np.ndarray, tangent: np.ndarray, q: np.ndarray) -> np.ndarray:
    chord = q - p
    cross = tangent[:, 0] * chord[:, 1] - tangent[:, 1] * chord[:, 0]
    phi = np.arctan2(cross, np.einsum("ij,ij->i", tangent, chord))
    return np.tan(phi / 2.0)


def _dist_own(pts: np.ndarray, s: np.ndarray, e: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (M, K) of each row's points (M, K, 2) to that row's one segment s->e with bulge b.

    Arcs exact, for sweeps up to 180 deg (a biarc's halves sweep at most 90): a point lies over the
    arc when it is on the inner side of both radii to the ends.
    """
    out = np.empty(pts.shape[:2])
    arc = b != 0
    li = np.flatnonzero(~arc)
    if len(li):
        ss, d = s[li], e[li] - s[li]
        ll = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
        rel = pts[li] - ss[:, None, :]
        tt = np.clip(np.einsum("mkj,mj->mk", rel, d) / ll[:, None], 0.0, 1.0)
        q = rel - tt[..., None] * d[:, None, :]
        out[li] = np.hypot(q[..., 0], q[..., 1])
    ai = np.flatnonzero(arc)
    if len(ai):
        c, r = arc_geometry(s[ai], e[ai], b[ai])
        rel = pts[ai] - c[:, None, :]
        rx, ry = rel[..., 0], rel[..., 1]
        vs, ve = s[ai] - c, e[ai] - c
        sgn = np.sign(b[ai])[:, None]
        on = ((vs[:, 0, None] * ry - vs[:, 1, None] * rx) * sgn >= 0) & \
             ((rx * ve[:, 1, None] - ry * ve[:, 0, None]) * sgn >= 0)
        d_arc = np.abs(np.hypot(rx, ry) - r[:, None])
        ps, pe = pts[ai] - s[ai, None, :], pts[ai] - e[ai, None, :]
        d_end = np.sqrt(np.minimum(ps[..., 0] ** 2 + ps[..., 1] ** 2, pe[..., 0] ** 2 + pe[..., 1] ** 2))
        out[ai] = np.where(on, d_arc, d_end)
    return out


def _initial(jobs: list[SplineJob]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Knot intervals inside each job's span: (job, knot span index, a, b)."""
    js, ii, aa, bb = [], [], [], []
    for k, jb in enumerate(jobs):
        inner = np.unique(jb.knots[(jb.knots > jb.t0 + 1e-12) & (jb.knots < jb.t1 - 1e-12)])
        edges = np.concatenate([[jb.t0], inner, [jb.t1]])
        keep = np.diff(edges) > 1e-12
        a = edges[:-1][keep]
        span = np.searchsorted(jb.knots, a, side="right") - 1
        ii.append(np.clip(span, jb.degree, len(jb.ctrl) - 1))
        js.append(np.full(int(keep.sum()), k))
        aa.append(a)
        bb.append(edges[1:][keep])
    return (np.concatenate(js).astype(np.int64), np.concatenate(ii).astype(np.int64), np.concatenate(aa),
            np.concatenate(bb))


def fit_splines(jobs: list[SplineJob], tol: float) -> Segments:
    """Biarcs (else chords) within ``tol`` of every job's curve, projected to XY, all in one pass."""
    if not jobs:
        return Segments.empty()
    curves = _Splines(jobs)
    job, knot, a, b = _initial(jobs)
    depth = np.zeros(len(job), dtype=np.int64)
    out_s, out_e, out_b, out_j, out_t = [], [], [], [], []
    chord_job, chord_k, chord_a, chord_b = [], [], [], []
    frac = np.linspace(0.0, 1.0, _SAMPLES)
    while len(job):
        span = b - a
        params = a[:, None] + span[:, None] * frac[None, :]
        pts, _ = curves.eval(job, knot, params)
        p0, p1 = pts[:, 0], pts[:, -1]
        _, tan = curves.eval(job, knot, np.stack([a, b], axis=1), deriv=True)
        t0, ok0 = _unit(tan[:, 0])
        t1, ok1 = _unit(tan[:, 1])
        cusp = np.flatnonzero(~(ok0 & ok1))
        if len(cusp):  # zero derivative (a cusp, repeated control points): the limit of the secant
            h = span[cusp] * 1e-2  # (the curve moves like h^3 there: a shorter secant drowns in rounding)
            near, _ = curves.eval(job[cusp], knot[cusp], np.stack([a[cusp] + h, b[cusp] - h], axis=1))
            u0, v0 = _unit(near[:, 0] - p0[cusp], 0.0)
            u1, v1 = _unit(p1[cusp] - near[:, 1], 0.0)
            t0[cusp] = np.where(ok0[cusp, None], t0[cusp], u0)
            t1[cusp] = np.where(ok1[cusp, None], t1[cusp], u1)
            ok0[cusp] |= v0
            ok1[cusp] |= v1
        joint, b0, b1, ok = _biarcs(p0, t0, p1, t1)
        ok &= ok0 & ok1
        inner = pts[:, 1:-1]
        dist = np.minimum(_dist_own(inner, p0, joint, np.where(ok, b0, 0.0)),
                          _dist_own(inner, joint, p1, np.where(ok, b1, 0.0)))
        ok &= dist.max(axis=1) <= _MARGIN * tol
        good = np.flatnonzero(ok)
        out_s += [p0[good], joint[good]]
        out_e += [joint[good], p1[good]]
        out_b += [b0[good], b1[good]]
        out_j += [job[good], job[good]]
        out_t += [a[good], a[good] + 0.5 * span[good]]
        bad = ~ok
        split = bad & (depth < _MAX_DEPTH) & (span > 1e-9)
        give_up = bad & ~split
        chord_job.append(job[give_up])
        chord_k.append(knot[give_up])
        chord_a.append(a[give_up])
        chord_b.append(b[give_up])
        m = 0.5 * (a + b)
        job = np.concatenate([job[split], job[split]])
        knot = np.concatenate([knot[split], knot[split]])
        a, b = np.concatenate([a[split], m[split]]), np.concatenate([m[split], b[split]])
        depth = np.concatenate([depth[split], depth[split]]) + 1
    cs, ce, cj, ct = _chords(curves, np.concatenate(chord_job), np.concatenate(chord_k),
                             np.concatenate(chord_a), np.concatenate(chord_b), tol)
    src = np.array([j.src for j in jobs], dtype=np.int64)
    s = np.concatenate([*out_s, cs]).reshape(-1, 2)
    e = np.concatenate([*out_e, ce]).reshape(-1, 2)
    bl = np.concatenate([*out_b, np.zeros(len(cs))])
    jj = np.concatenate([*out_j, cj]).astype(np.int64)
    tt = np.concatenate([*out_t, ct])
    order = np.lexsort((tt, jj))  # each curve head to tail, in the order of the jobs
    order = order[np.hypot(*(e[order] - s[order]).T) > 1e-9]
    return Segments(s[order], e[order], bl[order], src[jj[order]])


def _chords(curves: _Splines, job: np.ndarray, knot: np.ndarray, a: np.ndarray, b: np.ndarray, tol: float
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Chords within ``tol`` (9 samples each) by bisection, for intervals no biarc fits."""
    out_s, out_e, out_j, out_t = [np.zeros((0, 2))], [np.zeros((0, 2))], [np.zeros(0, dtype=np.int64)], [np.zeros(0)]
    frac = np.linspace(0.0, 1.0, 9)
    depth = 0
    while len(job):
        pts, _ = curves.eval(job, knot, a[:, None] + (b - a)[:, None] * frac[None, :])
        p0, p1 = pts[:, 0], pts[:, -1]
        dev = _dist_own(pts, p0, p1, np.zeros(len(job))).max(axis=1)
        ok = (dev <= tol) | (depth >= _CHORD_DEPTH)
        out_s.append(p0[ok])
        out_e.append(p1[ok])
        out_j.append(job[ok])
        out_t.append(a[ok])
        m = 0.5 * (a + b)
        nk = ~ok
        job = np.concatenate([job[nk], job[nk]])
        knot = np.concatenate([knot[nk], knot[nk]])
        a, b = np.concatenate([a[nk], m[nk]]), np.concatenate([m[nk], b[nk]])
        depth += 1
    return np.concatenate(out_s), np.concatenate(out_e), np.concatenate(out_j), np.concatenate(out_t)


__all__ = ["SplineJob", "fit_splines"]
