"""Precision of a solved bundle adjustment, from the covariance: per point, and per observation.

The marginal covariance of each point is the 3x3 block of the inverse normal matrix, reached
through the Schur complement: ``V_p^-1 + Y_p^T S^-1 Y_p`` with ``Y = W V^-1`` (see
:mod:`schur`), scaled by the variance factor (the a-posteriori variance of unit weight).

The redundancy number of an observation, ``r_i = 2 - tr(J_i N^-1 J_i^T)`` (its two weighted
image coordinates less the part the adjustment spends on them), says how much of its error
shows in its residual; summed over a group of observations it is the divisor of that group's
variance component (:func:`redundancy`, used by :mod:`rejection`).  Observations that fix a
camera — the control targets, few per view — have small redundancy, so the spread of their
residuals alone understates their error.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg
from threadpoolctl import threadpool_limits

from cellctl.photogrammetry.ba import BAOptions, BAProblem, BAResult, _Solver
from cellctl.photogrammetry.schur import SchurStructure, point_covariances


@dataclass
class _Inverse:
    """The pieces of the inverse normal matrix of a solved problem (observations sorted by point)."""

    st: SchurStructure
    order: np.ndarray        # sorted position k holds the input observation order[k]
    a: np.ndarray            # (nobs, 2, m) weighted camera-side Jacobians
    jx: np.ndarray           # (nobs, 2, 3) weighted point Jacobians
    s_inv: np.ndarray        # inverse of the reduced camera system (fixed columns 0)
    yt: np.ndarray           # (nobs, 3, m) V^-1 W_o^T
    cov: np.ndarray          # (npt, 3, 3) marginal point covariances, unit variance factor
    frozen: np.ndarray       # (npt,) points without parameters (fixed, unseen, undetermined)
    undetermined: np.ndarray  # (npt,) points the observations do not determine
    n_par: int


def _inverse(prob: BAProblem, result: BAResult, points: bool = True) -> _Inverse:
    """The inverse's pieces; without ``points``, no point covariances (``yt``, ``cov`` left empty)."""
    sp, order = replace(prob, cams=result.cams, points=result.points, intrinsics=result.intrinsics).sorted_by_point()
    solver = _Solver(sp, BAOptions(loss="none"))
    # points whose block is singular (fewer than two rays, or rays in one line) have no precision
    v_blocks = solver.linearise(sp.cams, sp.points, sp.intrinsics).v
    undetermined = ~solver.frozen_pt & (np.linalg.eigvalsh(v_blocks)[:, 0] <= 1e-12 * np.maximum(
        np.abs(v_blocks).max(axis=(1, 2)), 1e-300))
    solver.frozen_pt = solver.frozen_pt | undetermined
    with threadpool_limits(1, user_api="blas"):
        lin = solver.linearise(sp.cams, sp.points, sp.intrinsics)
        s, _, ell, z, _, _ = solver.reduce(lin, 0.0)
        st = solver.st
        frozen = solver.frozen_pt
        keep = np.setdiff1d(np.arange(st.n_reduced), lin.fixed_cols)
        s_inv = np.zeros_like(s)
        s_inv[np.ix_(keep, keep)] = scipy.linalg.pinvh(s[np.ix_(keep, keep)])
        if points:
            yt = ell[st.obs_pt] @ z                      # V^-1 W_o^T = L Z_o
            v_inv = ell @ np.swapaxes(ell, 1, 2)
            cov = point_covariances(st, s_inv, yt, v_inv)
        else:
            yt, cov = np.zeros((0, 3, z.shape[2])), np.zeros((0, 3, 3))
    return _Inverse(st, order, lin.a, lin.jx, s_inv, yt, cov, frozen, undetermined,
                    len(keep) + 3 * int((~frozen).sum()))


def variance_factor(prob: BAProblem, result: BAResult, n_par: int) -> float:
    """A-posteriori variance of unit weight ``sum (r / sigma)^2 / (n_res - n_par)``."""
    r = result.residuals if prob.obs_sigma is None else result.residuals / np.asarray(prob.obs_sigma)[:, None]
    return float(np.sum(r * r)) / max(2 * len(prob.uv) - n_par, 1)


def point_precision(prob: BAProblem, result: BAResult) -> np.ndarray:
    """Per-point standard deviations (npt, 3) in the points' unit, from the covariance.

    The marginal covariance of each point (the inverse of the normal matrix restricted to it,
    through the Schur complement) scaled by the variance factor ``sum r^2 / (n_res - n_par)``.
    Fixed points get 0, points the observations do not determine (one ray) inf. Needs a datum
    (control points or fixed cameras).
    """
    inv = _inverse(prob, result)
    sigma2 = variance_factor(prob, result, inv.n_par)
    sd = np.sqrt(np.clip(inv.cov[:, [0, 1, 2], [0, 1, 2]], 0.0, None) * sigma2)
    sd[inv.frozen] = 0.0
    sd[inv.undetermined] = np.inf
    return sd


def redundancy(prob: BAProblem, result: BAResult) -> np.ndarray:
    """Redundancy number (nobs,) of every observation, in the input order: 2 - tr(J_i N^-1 J_i^T).

    Between 0 (the observation is reproduced exactly whatever its error) and 2; they sum to the
    degrees of freedom ``n_res - n_par``.  With ``J_i = [A_i, B_i]`` (camera side, point) and
    ``N^-1`` through the Schur complement: ``A S^-1 A^T - 2 B V^-1 W^T S^-1 A^T + B C_p B^T``
    (``C_p`` the point's marginal covariance), the middle term summed over the point's observations.
    """
    inv = _inverse(prob, result)
    st, cols, a, b = inv.st, inv.st.cam_cols, inv.a, inv.jx
    n = len(st.obs_pt)
    with threadpool_limits(1, user_api="blas"):
        s_oo = inv.s_inv[cols[st.obs_cam][:, :, None], cols[st.obs_cam][:, None, :]]
        h = np.einsum("nim,nmk,nik->n", a, s_oo, a)
        h += np.einsum("nij,njk,nik->n", b, inv.cov[st.obs_pt], b)
        # Q_pc for the camera of b: - sum over the point's observations a of yt_a S^-1[a's camera, b's camera]
        other = st.obs_cam[st.pair_a] != st.obs_cam[st.pair_b]
        pa = np.r_[st.pair_a, st.pair_b[other], np.arange(n)]
        pb = np.r_[st.pair_b, st.pair_a[other], np.arange(n)]
        sub = inv.s_inv[cols[st.obs_cam[pa]][:, :, None], cols[st.obs_cam[pb]][:, None, :]]
        q = np.zeros((n,) + inv.yt.shape[1:])
        np.add.at(q, pb, inv.yt[pa] @ sub)
        h -= 2.0 * np.einsum("nij,njm,nim->n", b, q, a)
    out = np.empty(n)
    out[inv.order] = 2.0 - h
    return out


def group_redundancy(prob: BAProblem, result: BAResult, groups: np.ndarray) -> np.ndarray:
    """Redundancy (ngroups,) of each group of observations (``groups`` (nobs,) int labels).

    The observations of fixed points (control targets) need only the camera block of ``N^-1``
    (``r_i = 2 - tr(A_i S^-1 A_i^T)``); when all observations of free points are in one group, that
    group's share follows from the total (the degrees of freedom) without the point blocks, which
    keeps this cheap for thousands of points.  Otherwise every observation's number is computed
    (:func:`redundancy`).
    """
    groups = np.asarray(groups, np.intp)
    ng = int(groups.max()) + 1 if len(groups) else 0
    inv = _inverse(prob, result, points=False)
    st = inv.st
    g_sorted = groups[inv.order]
    frozen_obs = inv.frozen[st.obs_pt]
    free_groups = np.unique(g_sorted[~frozen_obs])
    if len(free_groups) > 1:
        return np.bincount(groups, weights=redundancy(prob, result), minlength=ng)
    cols = st.cam_cols[st.obs_cam[frozen_obs]]
    a = inv.a[frozen_obs]
    with threadpool_limits(1, user_api="blas"):
        s_oo = inv.s_inv[cols[:, :, None], cols[:, None, :]]
        r_frozen = 2.0 - np.einsum("nim,nmk,nik->n", a, s_oo, a)
    out = np.bincount(g_sorted[frozen_obs], weights=r_frozen, minlength=ng).astype(float)
    if len(free_groups):
        out[free_groups[0]] += (2 * len(st.obs_pt) - inv.n_par) - r_frozen.sum()
    return out
