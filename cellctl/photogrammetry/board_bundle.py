"""Calibration bundle adjustment with the board's own points released (Strobl & Hirzinger, 2011).

A printed board is never the ideal grid: printers scale x and y differently by a few tenths of
a percent and paper is not flat.  Those errors are the same in every view, so the board's point
positions (mm) can be estimated with the camera, as OpenCV's ``calibrateCameraRO`` does; this is
the same model (pinhole + Brown k1 k2 p1 p2 k3, every view seeing every point in one labelling)
solved by a dense Levenberg-Marquardt with analytic Jacobians from ``cv2.projectPoints``, so a
leave-one-view-out study takes seconds rather than minutes.  The datum (the board frame and its
scale) is kept by holding three board points at their nominal positions, OpenCV's choice: the
first point, the end of the first row and the last point.

Units: board mm, image px, rotations rad (Rodrigues vectors).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from threadpoolctl import threadpool_limits


@dataclass
class BundleResult:
    """K (3, 3), dist (5,), per-view rvecs/tvecs, the board points (N, 3) mm, RMS px over all points."""

    K: np.ndarray
    dist: np.ndarray
    rvecs: list[np.ndarray]
    tvecs: list[np.ndarray]
    board: np.ndarray
    rms_px: float
    iterations: int


def _unpack(x: np.ndarray, n_views: int, board0: np.ndarray, free: np.ndarray):
    fx, fy, cx, cy = x[:4]
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    dist = x[4:9].copy()
    poses = x[9:9 + 6 * n_views].reshape(n_views, 6)
    board = board0.copy()
    board[free] = x[9 + 6 * n_views:].reshape(-1, 3)
    return K, dist, poses, board


def _residuals_and_jacobian(x, imgs, board0, free, want_jac: bool):
    n_views = len(imgs)
    K, dist, poses, board = _unpack(x, n_views, board0, free)
    npt = len(board)
    n_par = len(x)
    col_of_pt = np.full(npt, -1)
    col_of_pt[free] = 9 + 6 * n_views + 3 * np.arange(int(free.sum()))
    res = np.empty(2 * npt * n_views)
    jac = np.zeros((len(res), n_par)) if want_jac else None
    for v, img in enumerate(imgs):
        rv, tv = poses[v, :3], poses[v, 3:]
        uv, j = cv2.projectPoints(board, rv, tv, K, dist)
        rows = slice(2 * npt * v, 2 * npt * (v + 1))
        res[rows] = (uv.reshape(-1, 2) - img).ravel()
        if not want_jac:
            continue
        jac[rows, 0:2] = j[:, 6:8]
        jac[rows, 2:4] = j[:, 8:10]
        jac[rows, 4:9] = j[:, 10:15]
        jac[rows, 9 + 6 * v: 15 + 6 * v] = j[:, 0:6]
        R = cv2.Rodrigues(rv)[0]
        jt = j[:, 3:6].reshape(npt, 2, 3) @ R                    # d uv / d X = d uv / d t . R
        r0 = 2 * npt * v
        for i in np.flatnonzero(free):
            c = col_of_pt[i]
            jac[r0 + 2 * i: r0 + 2 * i + 2, c:c + 3] = jt[i]
    return res, jac


def adjust(*args, **kw) -> BundleResult:
    """See :func:`_adjust`; BLAS held to one thread (small dense products)."""
    with threadpool_limits(1, user_api="blas"):
        return _adjust(*args, **kw)


def _adjust(board: np.ndarray, imgs: list[np.ndarray], K: np.ndarray, dist: np.ndarray, rvecs, tvecs,
           release: bool = True, fixed: tuple[int, ...] | None = None, max_iterations: int = 100,
           tol: float = 1e-10) -> BundleResult:
    """Refine intrinsics, poses and (``release``) the board points from image points ``imgs`` (views x (N, 2)).

    ``board`` (N, 3) mm: the nominal board, also the start of the released points; ``fixed``: the
    three points held at ``board`` (the datum; default 0, N // 2, N - 1; calibration passes the
    first point, the end of the first row and the last point).
    """
    board = np.asarray(board, float)
    npt = len(board)
    free = np.zeros(npt, bool)
    if release:
        free[:] = True
        free[list(fixed if fixed is not None else (0, npt // 2, npt - 1))] = False
    x = np.concatenate([[K[0, 0], K[1, 1], K[0, 2], K[1, 2]], np.asarray(dist, float).ravel()[:5],
                        np.concatenate([np.r_[np.ravel(r), np.ravel(t)] for r, t in zip(rvecs, tvecs)]),
                        board[free].ravel()])
    imgs = [np.asarray(i, float).reshape(-1, 2) for i in imgs]
    res, jac = _residuals_and_jacobian(x, imgs, board, free, True)
    cost = float(res @ res)
    lam = 1e-4
    it = 0
    for it in range(1, max_iterations + 1):
        a = jac.T @ jac
        g = jac.T @ res
        d = np.diag(a).copy()
        d[d <= 0] = 1.0
        improved = False
        while lam < 1e12:
            try:
                step = np.linalg.solve(a + lam * np.diag(d), -g)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            x_new = x + step
            res_new, _ = _residuals_and_jacobian(x_new, imgs, board, free, False)
            cost_new = float(res_new @ res_new)
            if np.isfinite(cost_new) and cost_new < cost:
                improved = True
                break
            lam *= 10
        if not improved:
            break
        rel = (cost - cost_new) / max(cost, 1e-300)
        x, cost = x_new, cost_new
        lam = max(lam / 10, 1e-12)
        res, jac = _residuals_and_jacobian(x, imgs, board, free, True)
        if rel < tol:
            break
    K, dist, poses, brd = _unpack(x, len(imgs), board, free)
    rms = float(np.sqrt(cost / (len(res) / 2)))
    return BundleResult(K, dist, [p[:3].copy() for p in poses], [p[3:].copy() for p in poses], brd, rms, it)


def fit_pose(board: np.ndarray, img: np.ndarray, K: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World->camera pose (rvec, tvec) of one view with the intrinsics held: SQPnP then LM."""
    obj = np.asarray(board, np.float64).reshape(-1, 1, 3)
    uv = np.asarray(img, np.float64).reshape(-1, 1, 2)
    ok, rv, tv = cv2.solvePnP(obj, uv, K, dist, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        ok, rv, tv = cv2.solvePnP(obj, uv, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    rv, tv = cv2.solvePnPRefineLM(obj, uv, K, dist, rv, tv, crit)
    return rv.ravel(), tv.ravel()


def rms_of(board: np.ndarray, img: np.ndarray, K, dist, rvec, tvec) -> float:
    """RMS reprojection error (px, 2-D residual length) of one view."""
    uv = cv2.projectPoints(np.asarray(board, float), np.asarray(rvec, float), np.asarray(tvec, float), K, dist)[0]
    return float(np.sqrt(np.mean(np.sum((uv.reshape(-1, 2) - img) ** 2, axis=1))))
