"""Per-point precision of a solved bundle adjustment, from the covariance.

The marginal covariance of each point is the 3x3 block of the inverse normal matrix, reached
through the Schur complement: ``V_p^-1 + Y_p^T S^-1 Y_p`` with ``Y = W V^-1`` (see
:mod:`schur`), scaled by the variance factor (the a-posteriori variance of unit weight).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.linalg
from threadpoolctl import threadpool_limits

from cellctl.photogrammetry.ba import BAOptions, BAProblem, BAResult, _Solver
from cellctl.photogrammetry.schur import point_covariances


def point_precision(prob: BAProblem, result: BAResult) -> np.ndarray:
    """Per-point standard deviations (npt, 3) in the points' unit, from the covariance.

    The marginal covariance of each point (the inverse of the normal matrix restricted to it,
    through the Schur complement) scaled by the variance factor ``sum r^2 / (n_res - n_par)``.
    Fixed points get 0, points the observations do not determine (one ray) inf. Needs a datum
    (control points or fixed cameras).
    """
    order = np.argsort(prob.obs_pt, kind="stable")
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
        lo = ell[st.obs_pt]
        yt = lo @ z                                  # V^-1 W_o^T = L Z_o
        v_inv = ell @ np.swapaxes(ell, 1, 2)
        cov = point_covariances(st, s_inv, yt, v_inv)
    n_res = 2 * len(sp.uv)
    n_par = len(keep) + 3 * int((~frozen).sum())
    r = result.residuals if prob.obs_sigma is None else result.residuals / np.asarray(prob.obs_sigma)[:, None]
    sigma2 = float(np.sum(r * r)) / max(n_res - n_par, 1)
    sd = np.sqrt(np.clip(cov[:, [0, 1, 2], [0, 1, 2]], 0.0, None) * sigma2)
    sd[frozen] = 0.0
    sd[undetermined] = np.inf
    return sd
