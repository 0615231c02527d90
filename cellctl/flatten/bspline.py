"""A tensor-product cubic B-spline surface fitted to points over their parameter plane.

The surface is a height field ``h(u, v)`` (mm) above the PCA plane (:mod:`.surface`), fitted by
penalised least squares (P-spline: a small second-difference penalty keeps coefficients without data
defined) with design matrices from :meth:`scipy.interpolate.BSpline.design_matrix`. Sampling it on an
``N x M`` grid of u/v values gives nodes that lie on the u- and v-isoparametric curves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.interpolate import BSpline

from cellctl.errors import GeometryError
from cellctl.flatten.grid import IsoGrid
from cellctl.flatten.surface import MIN_POINTS, PlaneFrame, aligned_frame

DEGREE = 3


def _knots(lo: float, hi: float, n_coef: int) -> np.ndarray:
    inner = np.linspace(lo, hi, n_coef - DEGREE + 1)
    return np.concatenate([[lo] * DEGREE, inner, [hi] * DEGREE])


def _design(t: np.ndarray, x: np.ndarray) -> sp.csr_matrix:
    return BSpline.design_matrix(np.clip(x, t[0], t[-1]), t, DEGREE, extrapolate=True).tocsr()


def _row_kron(bu: sp.csr_matrix, bv: sp.csr_matrix, kv: int) -> sp.csr_matrix:
    """Row-wise Kronecker product: ``A[i, a * kv + b] = Bu[i, a] * Bv[i, b]``."""
    bu_d = bu.tocoo()
    bv_d = bv.tocoo()
    n = bu.shape[0]
    ru, cu, xu = bu_d.row, bu_d.col, bu_d.data
    rv, cv, xv = bv_d.row, bv_d.col, bv_d.data
    # pair every entry of row i in Bu with every entry of row i in Bv
    order_v = np.argsort(rv, kind="stable")
    rv, cv, xv = rv[order_v], cv[order_v], xv[order_v]
    start_v = np.searchsorted(rv, np.arange(n))
    count_v = np.bincount(rv, minlength=n)
    rep = count_v[ru]
    rows = np.repeat(ru, rep)
    offs = np.arange(int(rep.sum())) - np.repeat(np.cumsum(rep) - rep, rep)
    idx_v = np.repeat(start_v[ru], rep) + offs
    cols = np.repeat(cu, rep) * kv + cv[idx_v]
    vals = np.repeat(xu, rep) * xv[idx_v]
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, bu.shape[1] * kv))


def _second_diff(n: int) -> sp.csr_matrix:
    return sp.diags([np.ones(n - 2), -2 * np.ones(n - 2), np.ones(n - 2)], [0, 1, 2], shape=(n - 2, n)).tocsr()


@dataclass(frozen=True)
class BSplineSurface:
    """Height field over ``frame``'s plane; knots ``tu``, ``tv``; coefficients (Ku, Kv) mm."""

    frame: PlaneFrame
    tu: np.ndarray
    tv: np.ndarray
    coef: np.ndarray
    rms: float          # fit residual RMS, mm
    max_residual: float  # mm

    @property
    def u_range(self) -> tuple[float, float]:
        return float(self.tu[0]), float(self.tu[-1])

    @property
    def v_range(self) -> tuple[float, float]:
        return float(self.tv[0]), float(self.tv[-1])

    def height(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """h (mm) at scattered parameter points ``u``, ``v`` (mm)."""
        a = _row_kron(_design(self.tu, np.ravel(u)), _design(self.tv, np.ravel(v)), self.coef.shape[1])
        return a @ self.coef.ravel()

    def sample_grid(self, n_u: int, n_v: int) -> tuple[IsoGrid, np.ndarray, np.ndarray]:
        """Nodes on an ``n_u x n_v`` isoparametric grid over the whole parameter rectangle.

        Returns (grid, u values (n_u,), v values (n_v,)), mm.
        """
        if n_u < 3 or n_v < 3:
            raise GeometryError(f"grid {n_u}x{n_v}: needs at least 3x3 nodes")
        u = np.linspace(*self.u_range, n_u)
        v = np.linspace(*self.v_range, n_v)
        h = (_design(self.tu, u) @ self.coef) @ _design(self.tv, v).toarray().T
        uu, vv = np.meshgrid(u, v, indexing="ij")
        nodes = self.frame.from_plane(np.stack([uu, vv, h], -1).reshape(-1, 3)).reshape(n_u, n_v, 3)
        return IsoGrid(nodes), u, v


#: control-point counts per direction tried when none is given (chosen by generalised cross-validation)
COEF_CANDIDATES = (4, 5, 6, 8, 10, 12, 16, 20, 25, 30)


def _fit(frame: PlaneFrame, u: np.ndarray, v: np.ndarray, h: np.ndarray, ku: int, kv: int,
         smoothing: float) -> BSplineSurface:
    tu = _knots(float(u.min()), float(u.max()), ku)
    tv = _knots(float(v.min()), float(v.max()), kv)
    a = _row_kron(_design(tu, u), _design(tv, v), kv)
    du = sp.kron(_second_diff(ku), sp.identity(kv))
    dv = sp.kron(sp.identity(ku), _second_diff(kv))
    pen = (du.T @ du + dv.T @ dv) * (smoothing * len(h) / (ku * kv))
    lhs = (a.T @ a + pen).tocsc()
    try:
        c = spla.splu(lhs).solve(a.T @ h)
    except RuntimeError as err:
        raise GeometryError(f"B-spline fit singular ({err}); the points do not cover the surface") from err
    res = a @ c - h
    return BSplineSurface(frame, tu, tv, c.reshape(ku, kv), float(np.sqrt(np.mean(res ** 2))),
                          float(np.abs(res).max()))


def fit_bspline(points: np.ndarray, frame: PlaneFrame | None = None, n_coef: tuple[int, int] | None = None,
                smoothing: float = 1e-5) -> BSplineSurface:
    """Fit a cubic B-spline height field to ``points`` (n, 3) mm over their PCA plane (or ``frame``),
    axes aligned with the footprint's minimum-area rectangle.

    ``n_coef`` control points per direction; by default the square count ``k x k`` from
    :data:`COEF_CANDIDATES` (4, and larger ones with ``k^2 < n - 4``) that minimises the generalised cross-validation
    score ``n * RSS / (n - k^2)^2``. ``smoothing`` is the weight of the second-difference penalty
    relative to the data term.
    """
    p = np.asarray(points, dtype=float)
    if len(p) < MIN_POINTS:
        raise GeometryError(f"too few points to fit a surface: {len(p)} (need at least {MIN_POINTS})")
    frame = frame or aligned_frame(p)
    uvh = frame.to_plane(p)
    u, v, h = uvh[:, 0], uvh[:, 1], uvh[:, 2]
    n = len(p)
    if n_coef is not None:
        ku, kv = n_coef
        if ku < 4 or kv < 4 or ku * kv > n:
            raise GeometryError(f"too few points ({n}) for a {ku}x{kv} B-spline surface (at least 4x4)")
        return _fit(frame, u, v, h, ku, kv, smoothing)
    best: BSplineSurface | None = None
    best_score = np.inf
    for k in COEF_CANDIDATES:
        if k > 4 and k * k >= n - 4:
            break
        surf = _fit(frame, u, v, h, k, k, smoothing)            # 4 x 4 is always tried (n >= 16)
        score = n * n * surf.rms ** 2 / max(n - k * k, 1) ** 2
        if best is None or score < best_score:
            best, best_score = surf, score
    assert best is not None
    return best
