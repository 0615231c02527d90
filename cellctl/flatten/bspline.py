"""A tensor-product cubic B-spline surface fitted to points over their parameter plane.

The surface is a height field ``h(u, v)`` (mm) above the PCA plane (:mod:`.surface`), fitted by
penalised least squares (P-spline: a small penalty on every third derivative keeps coefficients
without data defined and leaves the curvature unbent) with design matrices from
:meth:`scipy.interpolate.BSpline.design_matrix`; continued beyond the data in :mod:`.extend`. Sampling it on an
``N x M`` grid of u/v values gives nodes that lie on the u- and v-isoparametric curves.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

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
    """Design matrix at ``x``; beyond the knots the end polynomial pieces are continued."""
    return BSpline.design_matrix(np.asarray(x, dtype=float), t, DEGREE, extrapolate=True).tocsr()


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


def _second_diff(n: int, order: int = 2) -> sp.csr_matrix:
    """Difference operator of ``order`` (1, 2 or 3) on ``n`` coefficients."""
    if order == 3:
        return sp.diags([-np.ones(n - 3), 3 * np.ones(n - 3), -3 * np.ones(n - 3), np.ones(n - 3)], [0, 1, 2, 3],
                        shape=(n - 3, n)).tocsr()
    if order == 1:
        return sp.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], shape=(n - 1, n)).tocsr()
    return sp.diags([np.ones(n - 2), -2 * np.ones(n - 2), np.ones(n - 2)], [0, 1, 2], shape=(n - 2, n)).tocsr()


def _penalty(ku: int, kv: int, order: int) -> sp.csr_matrix:
    """Roughness penalty on the (ku, kv) coefficients. ``order`` 2: second differences along u and
    along v (bending). ``order`` 3: every third difference, the mixed ones too, with the binomial
    weights of the third-derivative norm (u^3, 3 u^2 v, 3 u v^2, v^3), so that where no data holds
    the surface it continues as a quadratic (its curvature carried on; the pure u/v terms alone
    would let a corner beyond the data follow any biquadratic)."""
    iu, iv = sp.identity(ku), sp.identity(kv)
    if order != 3:
        du, dv = sp.kron(_second_diff(ku, order), iv), sp.kron(iu, _second_diff(kv, order))
        return (du.T @ du + dv.T @ dv).tocsr()
    terms = [(sp.kron(_second_diff(ku, 3), iv), 1.0), (sp.kron(iu, _second_diff(kv, 3)), 1.0),
             (sp.kron(_second_diff(ku, 2), _second_diff(kv, 1)), 3.0),
             (sp.kron(_second_diff(ku, 1), _second_diff(kv, 2)), 3.0)]
    return sum((w * (d.T @ d) for d, w in terms), sp.csr_matrix((ku * kv, ku * kv))).tocsr()


@dataclass(frozen=True)
class BSplineSurface:
    """Height field over ``frame``'s plane; knots ``tu``, ``tv``; coefficients (Ku, Kv) mm."""

    frame: PlaneFrame
    tu: np.ndarray
    tv: np.ndarray
    coef: np.ndarray
    rms: float          # fit residual RMS, mm
    max_residual: float  # mm
    extent: tuple[float, float, float, float] | None = None  # (u0, u1, v0, v1) mm sampled, if beyond the knots

    @property
    def u_range(self) -> tuple[float, float]:
        """Sampled u range, mm: the knots' (the data's), or the wider ``extent`` (the surface's end
        pieces continued to an outline beyond the outer points)."""
        return (float(self.tu[0]), float(self.tu[-1])) if self.extent is None else self.extent[:2]

    @property
    def v_range(self) -> tuple[float, float]:
        return (float(self.tv[0]), float(self.tv[-1])) if self.extent is None else self.extent[2:]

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


def _system(tu: np.ndarray, tv: np.ndarray, u: np.ndarray, v: np.ndarray, ku: int, kv: int, smoothing: float,
            order: int = 2) -> tuple[sp.csr_matrix, sp.csc_matrix]:
    """Design matrix at the data and the penalised normal matrix of the fit."""
    a = _row_kron(_design(tu, u), _design(tv, v), kv)
    pen = _penalty(ku, kv, order) * (smoothing * len(u) / (ku * kv))
    return a, (a.T @ a + pen).tocsc()


#: a prior shape: heights (n,) mm at parameter points u, v (n,) mm, and where it is defined (n,) bool
Prior = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def _prior_coef(tu: np.ndarray, tv: np.ndarray, prior: Prior, zone_uv: np.ndarray) -> np.ndarray:
    """Coefficients (ku * kv,) of the prior shape on the knots ``tu``, ``tv``: fitted to it on a grid
    of 4 samples per coefficient inside ``zone_uv`` (the outline, widened by one knot span) where it is
    defined; elsewhere continued by a small third-difference penalty."""
    import shapely

    ku, kv = len(tu) - DEGREE - 1, len(tv) - DEGREE - 1
    gu, gv = np.meshgrid(np.linspace(tu[0], tu[-1], 4 * ku), np.linspace(tv[0], tv[-1], 4 * kv), indexing="ij")
    gu, gv = gu.ravel(), gv.ravel()
    span = max(tu[DEGREE + 1] - tu[DEGREE], tv[DEGREE + 1] - tv[DEGREE])
    zone = shapely.Polygon(zone_uv).buffer(span)
    h, ok = prior(gu, gv)
    ok &= shapely.contains_xy(zone, gu, gv)
    b = _row_kron(_design(tu, gu[ok]), _design(tv, gv[ok]), kv)
    return spla.splu((b.T @ b + 1e-6 * _penalty(ku, kv, 3)).tocsc()).solve(b.T @ h[ok])


def penalised_fit(frame: PlaneFrame, u: np.ndarray, v: np.ndarray, h: np.ndarray, ku: int, kv: int,
         smoothing: float, extent: np.ndarray | None = None, order: int = 2,
         prior: Prior | None = None) -> BSplineSurface:
    """Penalised least-squares fit; with ``prior`` (and ``extent``, the outline's parameter points) the
    penalty is on the surface's difference from the prior shape."""
    uu = u if extent is None else np.concatenate([u, extent[:, 0]])
    vv = v if extent is None else np.concatenate([v, extent[:, 1]])
    tu = _knots(float(uu.min()), float(uu.max()), ku)
    tv = _knots(float(vv.min()), float(vv.max()), kv)
    a, lhs = _system(tu, tv, u, v, ku, kv, smoothing, order)
    rhs = a.T @ h
    if prior is not None and extent is not None:
        rhs = rhs + (lhs - a.T @ a) @ _prior_coef(tu, tv, prior, extent)
    try:
        c = spla.splu(lhs).solve(rhs)
    except RuntimeError as err:
        raise GeometryError(f"B-spline fit singular ({err}); the points do not cover the surface") from err
    res = a @ c - h
    return BSplineSurface(frame, tu, tv, c.reshape(ku, kv), float(np.sqrt(np.mean(res ** 2))),
                          float(np.abs(res).max()))


def _gcv_fit(frame: PlaneFrame, u: np.ndarray, v: np.ndarray, h: np.ndarray, smoothing: float,
             order: int) -> BSplineSurface:
    """The k x k fit (k from :data:`COEF_CANDIDATES`) with the least generalised cross-validation score."""
    n = len(h)
    best: BSplineSurface | None = None
    best_score = np.inf
    for k in COEF_CANDIDATES:
        if k > 4 and k * k >= n - 4:
            break
        surf = penalised_fit(frame, u, v, h, k, k, smoothing, order=order)   # 4 x 4 is always tried (n >= 16)
        score = n * n * surf.rms ** 2 / max(n - k * k, 1) ** 2
        if best is None or score < best_score:
            best, best_score = surf, score
    assert best is not None
    return best


def fit_bspline(points: np.ndarray, frame: PlaneFrame | None = None, n_coef: tuple[int, int] | None = None,
                smoothing: float = 1e-5, order: int = 3) -> BSplineSurface:
    """Fit a cubic B-spline height field to ``points`` (n, 3) mm over their PCA plane (or ``frame``),
    axes aligned with the footprint's minimum-area rectangle.

    ``n_coef`` control points per direction; by default the square count ``k x k`` from
    :data:`COEF_CANDIDATES` (4, and larger ones with ``k^2 < n - 4``) that minimises the generalised cross-validation
    score ``n * RSS / (n - k^2)^2``. ``smoothing`` is the weight of the roughness penalty relative to the
    data term; ``order`` 3 (default) penalises every third derivative (:func:`_penalty`; on the
    synthetic cylinder, cone and sculpture the measured-region model is 0.019 / 0.013 / 0.034 mm off
    the true surface, against 0.019 / 0.021 / 0.051 mm with second differences), 2 second differences.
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
        return penalised_fit(frame, u, v, h, ku, kv, smoothing, order=order)
    return _gcv_fit(frame, u, v, h, smoothing, order)


#: a point whose fit residual exceeds this many robust standard deviations, and OUTLIER_FLOOR_MM, is an
#: outlier (a dot cut by the rim gives a point off the surface)
OUTLIER_SIGMAS = 5.0
OUTLIER_FLOOR_MM = 0.02


def drop_outliers(points: np.ndarray, rounds: int = 2, max_fraction: float = 0.05) -> tuple[np.ndarray, int]:
    """Measured points (n, 3) mm without those off a fitted surface by more than
    :data:`OUTLIER_SIGMAS` robust standard deviations (1.4826 x the median absolute residual) and by
    more than :data:`OUTLIER_FLOOR_MM`, fitted
    again after each round (at most ``rounds``; never more than ``max_fraction`` of the points).
    Returns (kept points, number dropped)."""
    p = np.asarray(points, dtype=float)
    keep = np.ones(len(p), bool)
    for _ in range(rounds):
        surf = fit_bspline(p[keep])
        uvh = surf.frame.to_plane(p)
        res = np.abs(surf.height(uvh[:, 0], uvh[:, 1]) - uvh[:, 2])
        out = res > max(OUTLIER_SIGMAS * 1.4826 * float(np.median(res[keep])), OUTLIER_FLOOR_MM)
        if not out.any() or out.sum() > max_fraction * len(p) or np.array_equal(~out, keep):
            break
        keep = ~out
    return p[keep], int((~keep).sum())


def sample_inside(surf: BSplineSurface, outline_uv: np.ndarray, step: float = 1.0) -> np.ndarray:
    """Surface points (n, 3) mm on a ``step`` mm parameter grid inside the closed parameter polygon
    ``outline_uv`` (k, 2) mm (e.g. the measured region: the outline of the outer points)."""
    import shapely

    poly = shapely.Polygon(outline_uv)
    (u0, v0), (u1, v1) = np.min(outline_uv, 0), np.max(outline_uv, 0)
    uu, vv = np.meshgrid(np.arange(u0, u1 + step, step), np.arange(v0, v1 + step, step), indexing="ij")
    u, v = uu.ravel(), vv.ravel()
    inside = shapely.contains_xy(poly, u, v)
    u, v = u[inside], v[inside]
    return surf.frame.from_plane(np.column_stack([u, v, surf.height(u, v)]))
