"""Bundle adjustment: sparse Levenberg-Marquardt with analytic Jacobians and the Schur complement.

Minimises ``1/2 sum rho(|r_i|^2)`` over camera poses, points and (optionally) shared
intrinsics, where ``r_i`` is the reprojection error of observation ``i`` in px and ``rho`` a
robust loss (none, Huber, Cauchy; applied by iteratively re-weighting with ``sqrt(rho')``).
Control points are points held fixed (datum and scale) or tied to a known position by a prior
of standard deviation ``sigma`` mm. The trust-region update follows Ceres' Levenberg-Marquardt
(radius ``mu``, damping ``diag(J^T J) / mu``, Nielsen's update of ``mu``).

Pure core: arrays in, arrays out; see :func:`solve` and :class:`BAProblem`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg
from threadpoolctl import threadpool_limits

from cellctl.errors import GeometryError
from cellctl.progress import report as report_progress
from cellctl.photogrammetry.projection import INTRINSIC_NAMES, ProjectionModel
from cellctl.photogrammetry.robust import loss_terms
from cellctl.photogrammetry.schur import (SchurStructure, by_camera, by_point, camera_pair_blocks, from_camera,
                                          per_camera_gram,
                                          scatter_blocks, subtract_pairs, sum_by_runs)

_DIAG_MIN, _DIAG_MAX = 1e-6, 1e32
_TRI_I, _TRI_J = np.triu_indices(3)  # the 6 distinct entries of a symmetric 3x3 block


@dataclass
class BAProblem:
    """One bundle-adjustment problem. Units are the model's (px for images; mm or BAL units for space)."""

    model: ProjectionModel
    cams: np.ndarray                  # (ncam, nc)
    points: np.ndarray                # (npt, 3)
    obs_cam: np.ndarray               # (nobs,) int
    obs_pt: np.ndarray                # (nobs,) int
    uv: np.ndarray                    # (nobs, 2) observed image points, px
    intrinsics: np.ndarray = field(default_factory=lambda: np.zeros(0))
    refine: tuple[str, ...] = ()      # names from INTRINSIC_NAMES to refine (BrownModel)
    fixed_points: np.ndarray | None = None   # (npt,) bool: held exactly (control points)
    fixed_cams: np.ndarray | None = None     # (ncam,) bool
    prior_points: np.ndarray | None = None   # (npt, 3) known positions for the prior
    prior_sigma: np.ndarray | None = None    # (npt,) std dev of the prior, inf = none
    obs_sigma: np.ndarray | None = None      # (nobs,) std dev of each observation, px (default 1)

    def sorted_by_point(self) -> tuple["BAProblem", np.ndarray]:
        """The same problem with its observations sorted by point, and the permutation used."""
        return self._permuted(np.argsort(self.obs_pt, kind="stable"))

    def sorted_by_camera(self) -> tuple["BAProblem", np.ndarray]:
        """The same problem with its observations sorted by camera, then point."""
        return self._permuted(np.lexsort((np.asarray(self.obs_pt), np.asarray(self.obs_cam))))

    def _permuted(self, order: np.ndarray) -> tuple["BAProblem", np.ndarray]:
        sig = None if self.obs_sigma is None else np.asarray(self.obs_sigma, float)[order]
        return replace(self, obs_cam=np.asarray(self.obs_cam)[order], obs_pt=np.asarray(self.obs_pt)[order],
                       uv=np.asarray(self.uv, float)[order], obs_sigma=sig), order


@dataclass(frozen=True)
class BAOptions:
    """Solver settings: loss 'none' | 'huber' | 'cauchy' with scale ``loss_scale`` px."""

    loss: str = "none"
    loss_scale: float = 1.0
    max_iterations: int = 100
    function_tolerance: float = 1e-6
    gradient_tolerance: float = 1e-10
    parameter_tolerance: float = 1e-8
    initial_radius: float = 1e4


@dataclass
class BAResult:
    """Solved parameters and the figures of the run (costs 1/2 sum rho, px^2; time s)."""

    cams: np.ndarray
    points: np.ndarray
    intrinsics: np.ndarray
    initial_cost: float
    final_cost: float
    iterations: int
    successful: int
    time_s: float
    termination: str
    residuals: np.ndarray             # (nobs, 2) px, unweighted, at the solution
    history: list[float]


@dataclass
class _Lin:
    """One linearisation: weighted Jacobians (point order), camera-ordered A, U, g, V, gp."""

    a: np.ndarray            # (nobs, 2, m) camera-side Jacobian
    jx: np.ndarray           # (nobs, 2, 3) point Jacobian
    ac: np.ndarray           # (2 nobs, m) rows of a in camera order
    u: np.ndarray            # (n, n) camera-side block of J^T J
    g: np.ndarray            # (n,) camera-side gradient
    v: np.ndarray            # (npt, 3, 3) point blocks
    gp: np.ndarray           # (npt, 3) point gradients
    fixed_cols: np.ndarray   # reduced-system columns held fixed


def _mat_vec(m: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Batched (N,3,3) @ (N,3)."""
    return np.einsum("nij,nj->ni", m, x)


def _inverse_cholesky_factors(v: np.ndarray) -> np.ndarray:
    """``L`` (N,3,3) upper triangular with ``v^-1 = L L^T`` for symmetric positive definite v (N,3,3).

    Closed form: ``v = Lv Lv^T`` (Cholesky, lower) and ``L = Lv^-T``. Raises LinAlgError when a
    block is not positive definite.
    """
    a00 = v[:, 0, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        l00 = np.sqrt(a00)
        l10 = v[:, 1, 0] / l00
        l20 = v[:, 2, 0] / l00
        l11 = np.sqrt(v[:, 1, 1] - l10 * l10)
        l21 = (v[:, 2, 1] - l20 * l10) / l11
        l22 = np.sqrt(v[:, 2, 2] - l20 * l20 - l21 * l21)
    if not (np.all(np.isfinite(l22)) and np.all(l00 > 0) and np.all(l11 > 0) and np.all(l22 > 0)):
        raise np.linalg.LinAlgError("point block not positive definite")
    out = np.zeros_like(v)
    # inverse of the lower-triangular Lv, stored transposed
    i00, i11, i22 = 1.0 / l00, 1.0 / l11, 1.0 / l22
    i10 = -l10 * i00 * i11
    i21 = -l21 * i11 * i22
    i20 = (l10 * l21 - l11 * l20) * i00 * i11 * i22
    out[:, 0, 0], out[:, 1, 1], out[:, 2, 2] = i00, i11, i22
    out[:, 0, 1], out[:, 1, 2], out[:, 0, 2] = i10, i21, i20
    return out


class _Solver:
    """The LM loop over a problem whose observations are sorted by point."""

    def __init__(self, prob: BAProblem, opts: BAOptions) -> None:
        self.p, self.o = prob, opts
        ncam, nc = prob.cams.shape
        self.sel = np.array([INTRINSIC_NAMES.index(n) for n in prob.refine], dtype=np.intp)
        ni = len(self.sel)
        m = nc + ni
        cols = np.empty((ncam, m), dtype=np.intp)
        cols[:, :nc] = np.arange(ncam * nc).reshape(ncam, nc)
        cols[:, nc:] = ncam * nc + np.arange(ni)
        self.st = SchurStructure.build(prob.obs_cam, prob.obs_pt, ncam, cols, ncam * nc + ni)
        npt = len(prob.points)
        self.fixed_pt = np.zeros(npt, bool) if prob.fixed_points is None else prob.fixed_points.astype(bool)
        seen = np.zeros(npt, bool)
        seen[prob.obs_pt] = True
        self.frozen_pt = self.fixed_pt | ~seen
        self.fixed_cam = np.zeros(ncam, bool) if prob.fixed_cams is None else prob.fixed_cams.astype(bool)
        self.inv_sigma = None if prob.obs_sigma is None else 1.0 / np.asarray(prob.obs_sigma, float)
        if prob.prior_sigma is not None:
            w = np.where(np.isfinite(prob.prior_sigma), 1.0 / np.square(prob.prior_sigma), 0.0)
            self.prior_w = w
        else:
            self.prior_w = None

    # -- cost ---------------------------------------------------------------------------
    def residuals(self, cams: np.ndarray, pts: np.ndarray, intr: np.ndarray) -> np.ndarray:
        """Unweighted reprojection errors (nobs, 2) px."""
        p = self.p
        return p.model.project(cams, intr, p.obs_cam, pts[p.obs_pt]) - p.uv

    def cost(self, cams: np.ndarray, pts: np.ndarray, intr: np.ndarray, r: np.ndarray | None = None) -> float:
        """1/2 sum rho(|r / sigma|^2) (+ the priors); ``r`` the residuals if already known."""
        if r is None:
            r = self.residuals(cams, pts, intr)
        if self.inv_sigma is not None:
            r = r * self.inv_sigma[:, None]
        rho, _ = loss_terms(np.einsum("ij,ij->i", r, r), self.o.loss, self.o.loss_scale)
        c = 0.5 * float(rho.sum())
        if self.prior_w is not None:
            d = pts - self.p.prior_points
            c += 0.5 * float(np.sum(self.prior_w * np.einsum("ij,ij->i", d, d)))
        return c

    # -- linearisation -------------------------------------------------------------------
    def evaluate(self, cams: np.ndarray, pts: np.ndarray, intr: np.ndarray) -> tuple[float, tuple]:
        """Cost and the Jacobians at a point (for a step that will probably be accepted)."""
        jac = self.p.model.jacobians(cams, intr, self.p.obs_cam, pts[self.p.obs_pt])
        return self.cost(cams, pts, intr, jac[0] - self.p.uv), jac

    def linearise(self, cams: np.ndarray, pts: np.ndarray, intr: np.ndarray, jac: tuple | None = None) -> "_Lin":
        """Weighted Jacobians and the undamped blocks U (dense), g, V, gp."""
        p, st = self.p, self.st
        uv, jc, jx, ji = jac if jac is not None else p.model.jacobians(cams, intr, p.obs_cam, pts[p.obs_pt])
        r = uv - p.uv
        a = np.concatenate([jc, ji[:, :, self.sel]], axis=2) if len(self.sel) else jc
        if self.inv_sigma is not None:
            isg = self.inv_sigma[:, None]
            r = r * isg
            a = a * isg[:, :, None]
            jx = jx * isg[:, :, None]
        if self.o.loss != "none":
            _, w = loss_terms(np.einsum("ij,ij->i", r, r), self.o.loss, self.o.loss_scale)
            sw = np.sqrt(w)[:, None]
            r = r * sw
            a = a * sw[:, :, None]
            jx = jx * sw[:, :, None]
        n = st.n_reduced
        m = a.shape[2]
        # per camera: U_c = A_c^T A_c and g_c = A_c^T r_c over its stacked (2 n_c, m) rows
        ac = by_camera(st, a).reshape(-1, m)
        rc = by_camera(st, r).reshape(-1)
        bnd = st.cam_bounds
        u_cam = np.empty((len(st.cam_ids), m, m))
        g_cam = np.empty((len(st.cam_ids), m))
        for i in range(len(st.cam_ids)):
            blk = ac[2 * bnd[i]:2 * bnd[i + 1]]
            np.matmul(blk.T, blk, out=u_cam[i])
            np.matmul(blk.T, rc[2 * bnd[i]:2 * bnd[i + 1]], out=g_cam[i])
        seen_cols = st.cam_cols[np.asarray(st.cam_ids, dtype=np.intp)]
        u = np.zeros((n, n))
        scatter_blocks(u, seen_cols, seen_cols, u_cam)
        g = np.zeros(n)
        np.add.at(g, seen_cols, g_cam)
        # the 6 distinct entries of J^T J (3x3, symmetric) and J^T r per observation, in one array
        j0, j1 = jx[:, 0, :], jx[:, 1, :]                       # the two rows, (nobs, 3) each
        per_obs = np.empty((len(r), 9))
        for col, (i, j) in enumerate(zip(_TRI_I.tolist(), _TRI_J.tolist())):
            np.add(j0[:, i] * j0[:, j], j1[:, i] * j1[:, j], out=per_obs[:, col])
        per_obs[:, 6:] = j0 * r[:, 0, None] + j1 * r[:, 1, None]
        npt = len(pts)
        v = np.zeros((npt, 3, 3))
        gp = np.zeros((npt, 3))
        sums = sum_by_runs(by_point(st, per_obs), st.pt_starts)
        v[st.pt_ids[:, None], _TRI_I, _TRI_J] = sums[:, :6]
        v[st.pt_ids[:, None], _TRI_J, _TRI_I] = sums[:, :6]
        gp[st.pt_ids] = sums[:, 6:]
        if self.prior_w is not None:
            v[:, [0, 1, 2], [0, 1, 2]] += self.prior_w[:, None]
            gp += self.prior_w[:, None] * (pts - self.p.prior_points)
        fixed_cols = st.cam_cols[self.fixed_cam, : self.p.cams.shape[1]].ravel()
        g[fixed_cols] = 0.0
        gp[self.frozen_pt] = 0.0
        return _Lin(a, jx, ac, u, g, v, gp, fixed_cols)

    def reduce(self, lin: "_Lin", lam: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Damped reduced system: (S, rhs, L (npt,3,3) with V^-1 = L L^T, Z (nobs,3,m), diagonals)."""
        st = self.st
        du = np.clip(np.diag(lin.u), _DIAG_MIN, _DIAG_MAX)
        dv = np.clip(lin.v[:, [0, 1, 2], [0, 1, 2]], _DIAG_MIN, _DIAG_MAX)
        vd = lin.v.copy()
        vd[:, [0, 1, 2], [0, 1, 2]] += lam * dv
        vd[self.frozen_pt] = np.eye(3)
        ell = _inverse_cholesky_factors(vd)  # V^-1 = L L^T
        ell[self.frozen_pt] = 0.0
        jx, a = lin.jx, lin.a
        b = jx @ ell[st.obs_pt]                  # B_o = J_o L (2, 3)
        z = np.swapaxes(b, 1, 2) @ a             # Z_o = B_o^T A_o = L^T J_o^T A_o
        s = lin.u.copy()
        s[np.diag_indices_from(s)] += lam * du
        seen_cols = st.cam_cols[np.asarray(st.cam_ids, dtype=np.intp)]
        scatter_blocks(s, seen_cols, seen_cols, -per_camera_gram(st, z))
        subtract_pairs(s, st, camera_pair_blocks(st, z))
        # rhs = -g + W V^-1 gp, with W V^-1 gp = sum_o A_o^T J_o (V^-1 gp)_p
        zp = _mat_vec(ell, _mat_vec(np.swapaxes(ell, 1, 2), lin.gp))
        e = np.einsum("nij,nj->ni", jx, zp[st.obs_pt])
        ec = by_camera(st, e).reshape(-1)
        bnd = st.cam_bounds
        m = a.shape[2]
        rhs_cam = np.empty((len(st.cam_ids), m))
        for i in range(len(st.cam_ids)):
            np.matmul(lin.ac[2 * bnd[i]:2 * bnd[i + 1]].T, ec[2 * bnd[i]:2 * bnd[i + 1]], out=rhs_cam[i])
        rhs = -lin.g
        np.add.at(rhs, seen_cols, rhs_cam)
        fc = lin.fixed_cols
        if len(fc):
            s[fc, :] = 0.0
            s[:, fc] = 0.0
            s[fc, fc] = 1.0
            rhs[fc] = 0.0
        return s, rhs, ell, z, du, dv

    def back_substitute(self, lin: "_Lin", ell: np.ndarray, dc: np.ndarray) -> np.ndarray:
        """Point steps ``dp = V^-1 (-gp - W^T dc)`` (npt, 3)."""
        st = self.st
        bnd = st.cam_bounds
        e = np.empty(2 * len(st.obs_pt))
        for i, c in enumerate(st.cam_ids):
            np.matmul(lin.ac[2 * bnd[i]:2 * bnd[i + 1]], dc[st.cam_cols[c]], out=e[2 * bnd[i]:2 * bnd[i + 1]])
        eo = from_camera(st, e.reshape(-1, 2))
        q = lin.jx[:, 0, :] * eo[:, 0, None] + lin.jx[:, 1, :] * eo[:, 1, None]
        acc = np.zeros_like(lin.gp)
        acc[st.pt_ids] = sum_by_runs(by_point(st, q), st.pt_starts)
        return _mat_vec(ell, _mat_vec(np.swapaxes(ell, 1, 2), -lin.gp - acc))

    def solve_step(self, lin: "_Lin", lam: float) -> tuple[np.ndarray, np.ndarray, float] | None:
        """Damped step (dc, dp) and the model's predicted decrease, or None if not solvable."""
        try:
            s, rhs, ell, _, du, dv = self.reduce(lin, lam)
            dc = scipy.linalg.cho_solve(scipy.linalg.cho_factor(s, lower=True, check_finite=False), rhs,
                                        check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            return None
        dp = self.back_substitute(lin, ell, dc)
        dp[self.frozen_pt] = 0.0
        # predicted decrease of 1/2|r + J d|^2 for the step solving (H + lam D) d = -g
        pred = 0.5 * (lam * (dc @ (du * dc) + np.sum(dv * dp * dp)) - lin.g @ dc - np.sum(lin.gp * dp))
        return dc, dp, pred

    def apply(self, cams: np.ndarray, pts: np.ndarray, intr: np.ndarray, dc: np.ndarray,
              dp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Parameters after the step (dc on cameras and refined intrinsics, dp on points)."""
        ncam, nc = cams.shape
        new_cams = cams + dc[: ncam * nc].reshape(ncam, nc)
        new_intr = intr.copy()
        if len(self.sel):
            new_intr[self.sel] += dc[ncam * nc:]
        return new_cams, pts + dp, new_intr


def solve(prob: BAProblem, opts: BAOptions | None = None) -> BAResult:
    """Run the bundle adjustment; returns a :class:`BAResult` (input arrays are not modified).

    BLAS is held to one thread meanwhile: the products are small (one GEMM a camera pair) and
    threading them only costs synchronisation, badly so on a loaded machine.
    """
    with threadpool_limits(1, user_api="blas"):
        return _solve(prob, opts or BAOptions())


def _solve(prob: BAProblem, opts: BAOptions) -> BAResult:
    if len(prob.uv) == 0:
        raise GeometryError("bundle adjustment: no observations")
    t0 = time.perf_counter()
    sp, order = prob.sorted_by_camera()
    solver = _Solver(sp, opts)
    cams = np.array(prob.cams, float)
    pts = np.array(prob.points, float)
    intr = np.array(prob.intrinsics, float)
    cost = solver.cost(cams, pts, intr)
    initial = cost
    history = [cost]
    mu, nu = opts.initial_radius, 2.0
    termination = "max_iterations"
    it = succ = 0
    lin = solver.linearise(cams, pts, intr)
    while it < opts.max_iterations:
        it += 1
        gmax = max(float(np.abs(lin.g).max(initial=0.0)), float(np.abs(lin.gp).max(initial=0.0)))
        if gmax < opts.gradient_tolerance:
            termination = "gradient_tolerance"
            break
        step = solver.solve_step(lin, 1.0 / mu)
        if step is None:
            mu, nu = mu / nu, nu * 2.0
            continue
        dc, dp, pred = step
        xnorm = np.sqrt(np.sum(cams**2) + np.sum(pts**2) + np.sum(intr**2))
        snorm = np.sqrt(dc @ dc + np.sum(dp * dp))
        if snorm < opts.parameter_tolerance * (xnorm + opts.parameter_tolerance):
            termination = "parameter_tolerance"
            break
        nc_, np_, ni_ = solver.apply(cams, pts, intr, dc, dp)
        new_cost, jac = solver.evaluate(nc_, np_, ni_)
        rho = (cost - new_cost) / pred if pred > 0 else -1.0
        if np.isfinite(new_cost) and rho > 1e-3:
            succ += 1
            decrease = cost - new_cost
            cams, pts, intr, cost = nc_, np_, ni_, new_cost
            history.append(cost)
            report_progress("ba", ba_iteration=it, cost=cost, max_iterations=opts.max_iterations)
            mu = mu / max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            if decrease <= opts.function_tolerance * cost:
                termination = "function_tolerance"
                break
            lin = solver.linearise(cams, pts, intr, jac)
        else:
            mu, nu = mu / nu, nu * 2.0
            if mu < 1e-32:
                termination = "trust_region_collapsed"
                break
    res = np.empty_like(sp.uv)
    res[order] = solver.residuals(cams, pts, intr)
    return BAResult(cams, pts, intr, initial, cost, it, succ, time.perf_counter() - t0, termination,
                    res, history)
