"""The Schur complement over points of the bundle-adjustment normal equations.

The normal equations ``[[U, W], [W^T, V]] [dc; dp] = -[gc; gp]`` have a block-diagonal point
part ``V`` (one 3x3 block a point). Eliminating the points gives the reduced camera system
``S dc = -gc + W V^-1 gp`` with ``S = U - W V^-1 W^T``, which is small (6 or 9 parameters a
camera plus the shared intrinsics) and solved densely by Cholesky; the point steps follow as
``dp = V^-1 (-gp - W^T dc)``.

The sparsity is fixed for a problem, so :class:`SchurStructure` sorts the observations once:
by point (for the 3x3 blocks) and into pairs of observations of the same point, grouped by
camera pair (for ``W V^-1 W^T``), so every iteration is a few batched matrix products and
``np.add.reduceat`` over contiguous runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _runs(keys: np.ndarray) -> np.ndarray:
    """Start indices of the runs of equal values in the sorted array ``keys``."""
    if len(keys) == 0:
        return np.zeros(0, dtype=np.intp)
    return np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])


@dataclass
class SchurStructure:
    """Index bookkeeping for one problem; observations must be sorted by point index."""

    n_reduced: int            # size of the reduced (camera-side) system
    cam_cols: np.ndarray      # (ncam, m) columns of each camera's parameters in the reduced system
    obs_cam: np.ndarray       # (nobs,) camera of each observation
    obs_pt: np.ndarray        # (nobs,) point of each observation (sorted)
    pt_starts: np.ndarray     # start of each observed point's run of observations
    pt_ids: np.ndarray        # the observed points, in run order
    cam_order: np.ndarray     # observations ordered by camera
    cam_starts: np.ndarray    # runs of cam_order
    cam_ids: np.ndarray       # cameras of those runs
    pair_a: np.ndarray        # observation pairs (a, b) of the same point, sorted by camera pair
    pair_b: np.ndarray
    pair_starts: np.ndarray   # runs of equal camera pair
    pair_cams: np.ndarray     # (nruns, 2) the camera pair (ca <= cb) of each run

    @classmethod
    def build(cls, obs_cam: np.ndarray, obs_pt: np.ndarray, n_cams: int, cam_cols: np.ndarray,
              n_reduced: int) -> "SchurStructure":
        """Structure for observations ``(obs_cam, obs_pt)`` (sorted by point)."""
        if len(obs_pt) > 1 and np.any(np.diff(obs_pt) < 0):
            raise ValueError("observations must be sorted by point")
        pt_starts = _runs(obs_pt)
        pt_ids = obs_pt[pt_starts]
        cam_order = np.argsort(obs_cam, kind="stable")
        cam_starts = _runs(obs_cam[cam_order])
        counts = np.diff(np.r_[pt_starts, len(obs_pt)])
        pa, pb = _point_pairs(pt_starts, counts)
        ca, cb = obs_cam[pa], obs_cam[pb]
        keep = ca <= cb  # one of each unordered pair across cameras; all ordered pairs within one
        pa, pb, ca, cb = pa[keep], pb[keep], ca[keep], cb[keep]
        key = ca.astype(np.int64) * n_cams + cb
        order = np.argsort(key, kind="stable")
        pa, pb, key = pa[order], pb[order], key[order]
        starts = _runs(key)
        pair_cams = np.stack([key[starts] // n_cams, key[starts] % n_cams], -1)
        return cls(n_reduced, cam_cols, obs_cam, obs_pt, pt_starts, pt_ids, cam_order, cam_starts,
                   obs_cam[cam_order][cam_starts], pa, pb, starts, pair_cams)


def _point_pairs(starts: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All ordered pairs (a, b) of observation indices within each point's run."""
    sq = counts * counts
    total = int(sq.sum())
    run = np.repeat(np.arange(len(counts)), sq)
    local = np.arange(total) - np.repeat(np.cumsum(sq) - sq, sq)
    k = counts[run]
    return starts[run] + local // k, starts[run] + local % k


def sum_by_runs(values: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Sum ``values`` over the contiguous runs beginning at ``starts`` (axis 0)."""
    if len(starts) == 0:
        return np.zeros((0,) + values.shape[1:])
    return np.add.reduceat(values, starts, axis=0)


def scatter_blocks(out: np.ndarray, rows: np.ndarray, cols: np.ndarray, blocks: np.ndarray) -> None:
    """``out[rows[i][:,None], cols[i][None,:]] += blocks[i]`` for all i (duplicates summed)."""
    n = out.shape[1]
    flat = (rows[:, :, None] * n + cols[:, None, :]).ravel()
    out.ravel()[:] += np.bincount(flat, weights=blocks.ravel(), minlength=out.size)


def reduced_system(st: SchurStructure, u_cam: np.ndarray, g_cam: np.ndarray, wt_obs: np.ndarray,
                   v_inv: np.ndarray, g_pt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Build ``S`` and its right-hand side.

    ``u_cam`` (ncam, m, m) per-camera blocks of ``U`` (intrinsics included through
    ``cam_cols``), ``g_cam`` (ncam, m) gradient; ``wt_obs`` (nobs, 3, m) the transposed
    per-observation blocks ``W_o^T = J_point^T J_cam``; ``v_inv`` (npt, 3, 3) the inverse point
    blocks (zero for fixed points); ``g_pt`` (npt, 3).
    Returns ``(S, rhs, yt_obs)`` with ``yt_obs = V^-1 W_o^T`` (nobs, 3, m).
    """
    n = st.n_reduced
    cols = st.cam_cols
    nobs, _, m = wt_obs.shape
    s = np.zeros((n, n))
    scatter_blocks(s, cols, cols, u_cam)
    rhs = np.zeros(n)
    np.add.at(rhs, cols, -g_cam)
    vi = v_inv[st.obs_pt]
    yt = vi[:, :, 0, None] * wt_obs[:, None, 0, :] + vi[:, :, 1, None] * wt_obs[:, None, 1, :] \
        + vi[:, :, 2, None] * wt_obs[:, None, 2, :]
    gpo = g_pt[st.obs_pt]
    yg = yt[:, 0, :] * gpo[:, 0, None] + yt[:, 1, :] * gpo[:, 1, None] + yt[:, 2, :] * gpo[:, 2, None]
    np.add.at(rhs, cols[st.obs_cam], yg)
    t = camera_pair_blocks(st, yt, wt_obs)
    ca, cb = st.pair_cams[:, 0], st.pair_cams[:, 1]
    scatter_blocks(s, cols[ca], cols[cb], -t)
    off = ca != cb
    scatter_blocks(s, cols[cb[off]], cols[ca[off]], -np.swapaxes(t[off], 1, 2))
    return s, rhs, yt


def camera_pair_blocks(st: SchurStructure, yt: np.ndarray, wt: np.ndarray) -> np.ndarray:
    """``T[ca, cb] = sum_pairs Y_a W_b^T`` (nruns, m, m), one GEMM per camera pair.

    Gathering one camera pair's (3, m) blocks makes its run a contiguous (3 n, m) matrix, so
    its sum over pairs is a single ``A^T B`` product; gathering run by run keeps the copies in
    cache instead of streaming the whole pair list through memory.
    """
    nobs, _, m = wt.shape
    y2 = yt.reshape(nobs, 3 * m)
    w2 = wt.reshape(nobs, 3 * m)
    bounds = np.r_[st.pair_starts, len(st.pair_a)].tolist()
    pa, pb = st.pair_a, st.pair_b
    out = np.empty((len(st.pair_starts), m, m))
    for i in range(len(out)):
        lo, hi = bounds[i], bounds[i + 1]
        ya = y2[pa[lo:hi]].reshape(-1, m)
        wb = w2[pb[lo:hi]].reshape(-1, m)
        np.matmul(ya.T, wb, out=out[i])
    return out


def back_substitute(st: SchurStructure, dc: np.ndarray, wt_obs: np.ndarray, v_inv: np.ndarray,
                    g_pt: np.ndarray) -> np.ndarray:
    """Point steps ``dp = V^-1 (-gp - W^T dc)``, shape (npt, 3)."""
    wtdc = np.einsum("nkm,nm->nk", wt_obs, dc[st.cam_cols[st.obs_cam]])
    acc = np.zeros_like(g_pt)
    acc[st.pt_ids] = sum_by_runs(wtdc, st.pt_starts)
    return np.einsum("nij,nj->ni", v_inv, -g_pt - acc)


def point_covariances(st: SchurStructure, s_inv: np.ndarray, yt_obs: np.ndarray,
                      v_inv: np.ndarray) -> np.ndarray:
    """Marginal point covariances ``V^-1 + Y^T S^-1 Y`` (npt, 3, 3), in units of the variance factor.

    ``s_inv`` is the inverse of the undamped reduced system, ``yt_obs = V^-1 W_o^T`` undamped.
    """
    cols = st.cam_cols
    a, b = st.pair_a, st.pair_b
    ca, cb = st.obs_cam[a], st.obs_cam[b]
    sub = s_inv[cols[ca][:, :, None], cols[cb][:, None, :]]  # (npairs, m, m)
    term = yt_obs[a] @ sub @ np.swapaxes(yt_obs[b], 1, 2)
    # pairs hold one of each unordered cross-camera pair: add its transpose for the other
    off = ca != cb
    term[off] += np.swapaxes(term[off], 1, 2)
    cov = v_inv.copy()
    np.add.at(cov, st.obs_pt[a], term)
    return cov
