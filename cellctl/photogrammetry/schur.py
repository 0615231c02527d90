"""The Schur complement over points of the bundle-adjustment normal equations.

With the camera-side Jacobian ``A_o`` (2, m) and the point Jacobian ``J_o`` (2, 3) of each
observation ``o``, the normal equations ``[[U, W], [W^T, V]] [dc; dp] = -[gc; gp]`` have a
block-diagonal point part ``V`` (one 3x3 block a point). Eliminating the points gives the
reduced camera system ``S dc = -gc + W V^-1 gp`` with ``S = U - W V^-1 W^T``, small enough
(6 or 9 parameters a camera plus the shared intrinsics) to solve densely by Cholesky; the
point steps follow as ``dp = V^-1 (-gp - W^T dc)``.

With ``V_p^-1 = L_p L_p^T`` and ``Z_o = L_p^T J_o^T A_o`` (3, m), the product
``W V^-1 W^T`` is ``sum_p sum_{a,b in p} Z_a^T Z_b`` placed at the cameras of ``a`` and ``b``.
The sparsity is fixed for a problem, so :class:`SchurStructure` sorts the observations once:
by point (for the 3x3 blocks), by camera (one stacked matrix a camera) and into pairs of
observations of the same point seen by two different cameras, grouped by camera pair; every
iteration is then a few vectorised passes plus one small GEMM a camera and a camera pair.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def runs(keys: np.ndarray) -> np.ndarray:
    """Start indices of the runs of equal values in the sorted array ``keys``."""
    if len(keys) == 0:
        return np.zeros(0, dtype=np.intp)
    return np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])


def sum_by_runs(values: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Sum ``values`` over the contiguous runs beginning at ``starts`` (axis 0)."""
    if len(starts) == 0:
        return np.zeros((0,) + values.shape[1:])
    return np.add.reduceat(values, starts, axis=0)


def _point_pairs(starts: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All ordered pairs (a, b), a != b, of observation indices within each point's run."""
    sq = counts * counts
    total = int(sq.sum())
    run = np.repeat(np.arange(len(counts)), sq)
    local = np.arange(total) - np.repeat(np.cumsum(sq) - sq, sq)
    k = counts[run]
    a, b = starts[run] + local // k, starts[run] + local % k
    keep = a != b
    return a[keep], b[keep]


@dataclass
class SchurStructure:
    """Index bookkeeping for one problem (observations in any order; sorted by camera is fastest)."""

    n_reduced: int            # size of the reduced (camera-side) system
    cam_cols: np.ndarray      # (ncam, m) columns of each camera's parameters in the reduced system
    obs_cam: np.ndarray       # (nobs,) camera of each observation
    obs_pt: np.ndarray        # (nobs,) point of each observation
    pt_order: np.ndarray | None   # observations ordered by point (None: already so)
    pt_starts: np.ndarray     # start of each observed point's run in point order
    pt_ids: np.ndarray        # the observed points, in run order
    cam_order: np.ndarray | None  # observations ordered by camera (None: already so)
    cam_bounds: list[int]     # run boundaries in camera order (len = len(cam_ids) + 1)
    cam_ids: list[int]        # cameras of those runs
    pair_a: np.ndarray        # observation pairs (a, b) of one point, a's camera < b's camera
    pair_b: np.ndarray        # (or the same camera twice, then both orders), sorted by camera pair
    pair_bounds: list[int]    # run boundaries of equal camera pair
    pair_cams: np.ndarray     # (nruns, 2) the camera pair (ca <= cb) of each run
    pair_groups: list[int]    # run boundaries of equal first camera (len = groups + 1)

    @classmethod
    def build(cls, obs_cam: np.ndarray, obs_pt: np.ndarray, n_cams: int, cam_cols: np.ndarray,
              n_reduced: int) -> "SchurStructure":
        """Structure for observations ``(obs_cam, obs_pt)``."""
        n = len(obs_pt)
        pt_order = np.argsort(obs_pt, kind="stable")
        sorted_pt = obs_pt[pt_order]
        pt_starts = runs(sorted_pt)
        cam_order = np.argsort(obs_cam, kind="stable")
        cam_starts = runs(obs_cam[cam_order])
        counts = np.diff(np.r_[pt_starts, n])
        pa, pb = _point_pairs(pt_starts, counts)
        pa, pb = pt_order[pa], pt_order[pb]
        ca, cb = obs_cam[pa], obs_cam[pb]
        keep = ca <= cb
        pa, pb, ca, cb = pa[keep], pb[keep], ca[keep], cb[keep]
        key = ca.astype(np.int64) * n_cams + cb
        order = np.argsort(key, kind="stable")
        pa, pb, key = pa[order], pb[order], key[order]
        starts = runs(key)
        pair_cams = np.stack([key[starts] // n_cams, key[starts] % n_cams], -1)
        ident = np.arange(n)
        return cls(n_reduced, cam_cols, obs_cam, obs_pt, None if np.array_equal(pt_order, ident) else pt_order,
                   pt_starts, sorted_pt[pt_starts], None if np.array_equal(cam_order, ident) else cam_order,
                   np.r_[cam_starts, len(cam_order)].tolist(), obs_cam[cam_order][cam_starts].tolist(),
                   pa, pb, np.r_[starts, len(pa)].tolist(), pair_cams,
                   np.r_[runs(pair_cams[:, 0]), len(pair_cams)].tolist())


def by_point(st: SchurStructure, x: np.ndarray) -> np.ndarray:
    """Per-observation rows of ``x`` in point order."""
    return x if st.pt_order is None else x[st.pt_order]


def by_camera(st: SchurStructure, x: np.ndarray) -> np.ndarray:
    """Per-observation rows of ``x`` in camera order."""
    return x if st.cam_order is None else x[st.cam_order]


def from_camera(st: SchurStructure, xc: np.ndarray) -> np.ndarray:
    """Rows in camera order back to observation order."""
    if st.cam_order is None:
        return xc
    out = np.empty_like(xc)
    out[st.cam_order] = xc
    return out


def scatter_blocks(out: np.ndarray, rows: np.ndarray, cols: np.ndarray, blocks: np.ndarray) -> None:
    """``out[rows[i][:,None], cols[i][None,:]] += blocks[i]`` for all i (duplicates summed)."""
    n = out.shape[1]
    flat = (rows[:, :, None] * n + cols[:, None, :]).ravel()
    out.ravel()[:] += np.bincount(flat, weights=blocks.ravel(), minlength=out.size)


def scatter_vectors(out: np.ndarray, cams: list[int], cols: np.ndarray, vecs: np.ndarray) -> None:
    """``out[cols[c]] += vecs[i]`` for the cameras ``cams[i]``."""
    np.add.at(out, cols[np.asarray(cams, dtype=np.intp)], vecs)


def per_camera_gram(st: SchurStructure, x: np.ndarray) -> np.ndarray:
    """``sum_o X_o^T X_o`` per camera run (ncams_seen, m, m) for ``x`` (nobs, k, m) in point order."""
    m = x.shape[2]
    k = x.shape[1]
    xc = by_camera(st, x).reshape(-1, m)
    b = st.cam_bounds
    out = np.empty((len(st.cam_ids), m, m))
    for i in range(len(out)):
        blk = xc[b[i] * k:b[i + 1] * k]
        np.matmul(blk.T, blk, out=out[i])
    return out


def camera_pair_blocks(st: SchurStructure, z: np.ndarray) -> np.ndarray:
    """``T[ca, cb] = sum_pairs Z_a^T Z_b`` (nruns, m, m), one GEMM per camera pair.

    Gathering one camera pair's (3, m) blocks makes its run a contiguous (3 n, m) matrix, so
    its sum over pairs is a single ``A^T B`` product. The blocks are gathered once for all the
    pairs of one first camera (a cache-sized piece), then sliced run by run.
    """
    nobs, k, m = z.shape
    z2 = z.reshape(nobs, k * m)
    b = st.pair_bounds
    g = st.pair_groups
    pa, pb = st.pair_a, st.pair_b
    out = np.empty((len(b) - 1, m, m))
    for j in range(len(g) - 1):
        r0, r1 = g[j], g[j + 1]
        lo = b[r0]
        za = z2[pa[lo:b[r1]]].reshape(-1, m)
        zb = z2[pb[lo:b[r1]]].reshape(-1, m)
        for i in range(r0, r1):
            s0, s1 = k * (b[i] - lo), k * (b[i + 1] - lo)
            np.matmul(za[s0:s1].T, zb[s0:s1], out=out[i])
    return out


def subtract_pairs(s: np.ndarray, st: SchurStructure, t: np.ndarray) -> None:
    """``S -= T`` at the camera pairs' blocks, and ``T^T`` at the mirrored blocks."""
    cols = st.cam_cols
    ca, cb = st.pair_cams[:, 0], st.pair_cams[:, 1]
    if len(t):
        scatter_blocks(s, cols[ca], cols[cb], -t)
        off = ca != cb
        scatter_blocks(s, cols[cb[off]], cols[ca[off]], -np.swapaxes(t[off], 1, 2))


def point_covariances(st: SchurStructure, s_inv: np.ndarray, yt_obs: np.ndarray,
                      v_inv: np.ndarray) -> np.ndarray:
    """Marginal point covariances ``V^-1 + Y^T S^-1 Y`` (npt, 3, 3), in units of the variance factor.

    ``s_inv`` is the inverse of the undamped reduced system, ``yt_obs = V^-1 W_o^T`` (nobs, 3, m)
    undamped, ``v_inv`` the inverse point blocks.
    """
    cols = st.cam_cols
    n = len(st.obs_pt)
    # all ordered pairs of one point, the observation with itself included
    a = np.r_[st.pair_a, st.pair_b[st.obs_cam[st.pair_a] != st.obs_cam[st.pair_b]], np.arange(n)]
    b = np.r_[st.pair_b, st.pair_a[st.obs_cam[st.pair_a] != st.obs_cam[st.pair_b]], np.arange(n)]
    sub = s_inv[cols[st.obs_cam[a]][:, :, None], cols[st.obs_cam[b]][:, None, :]]
    term = yt_obs[a] @ sub @ np.swapaxes(yt_obs[b], 1, 2)
    cov = v_inv.copy()
    np.add.at(cov, st.obs_pt[a], term)
    return cov
