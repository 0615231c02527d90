"""Triangulation of points from several calibrated views: linear (DLT), then refined.

Views are given by world->camera poses (``x_cam = R X + t``, mm) and observations as
*normalised undistorted* image coordinates ``(x/z, y/z)`` (see ``CameraModel.undistort``), so
the lens model stays with the camera. Refinement minimises the reprojection error in px with
the full Brown model through :mod:`ba` with the cameras held fixed.
"""

from __future__ import annotations

import numpy as np

from cellctl.photogrammetry.ba import BAOptions, BAProblem, solve
from cellctl.photogrammetry.projection import BrownModel


def triangulate_linear(rmats: np.ndarray, tvecs: np.ndarray, xn: np.ndarray, obs_view: np.ndarray,
                       obs_point: np.ndarray, n_points: int) -> np.ndarray:
    """Linear least-squares (DLT) points (n_points, 3) mm from normalised observations.

    rmats (V, 3, 3), tvecs (V, 3): poses; xn (N, 2) normalised coordinates of observation i of
    point ``obs_point[i]`` in view ``obs_view[i]``. Each observation adds the two rows
    ``x P3 - P1`` and ``y P3 - P2`` of the homogeneous system; points with fewer than two
    observations come back as NaN.
    """
    p = np.concatenate([rmats, tvecs[:, :, None]], axis=2)[obs_view]  # (N, 3, 4)
    rows = np.empty((len(xn), 2, 4))
    rows[:, 0] = xn[:, 0, None] * p[:, 2] - p[:, 0]
    rows[:, 1] = xn[:, 1, None] * p[:, 2] - p[:, 1]
    # normal equations per point: A^T A (4x4), summed over the point's rows
    ata = np.einsum("nki,nkj->nij", rows, rows)
    acc = np.zeros((n_points, 4, 4))
    np.add.at(acc, obs_point, ata)
    counts = np.bincount(obs_point, minlength=n_points)
    out = np.full((n_points, 3), np.nan)
    ok = counts >= 2
    if not ok.any():
        return out
    # smallest eigenvector of A^T A; scale the translation column for conditioning
    _, vecs = np.linalg.eigh(acc[ok])
    h = vecs[:, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        out[ok] = h[:, :3] / h[:, 3:4]
    return out


def ray_angles(centres: np.ndarray, points: np.ndarray, obs_view: np.ndarray, obs_point: np.ndarray) -> np.ndarray:
    """Largest angle (rad) between the rays of each point's observations (0 for one ray)."""
    d = points[obs_point] - centres[obs_view]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    best = np.zeros(len(points))
    order = np.argsort(obs_point, kind="stable")
    op, dd = obs_point[order], d[order]
    starts = np.flatnonzero(np.r_[True, op[1:] != op[:-1]])
    ends = np.r_[starts[1:], len(op)]
    for s, e in zip(starts.tolist(), ends.tolist()):
        if e - s > 1:
            c = np.clip(dd[s:e] @ dd[s:e].T, -1.0, 1.0)
            best[op[s]] = float(np.arccos(c.min()))
    return best


def refine_points(points: np.ndarray, rvecs: np.ndarray, tvecs: np.ndarray, intrinsics: np.ndarray,
                  uv: np.ndarray, obs_view: np.ndarray, obs_point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points refined by minimising the reprojection error (px) with all cameras fixed.

    intrinsics: ``fx fy cx cy k1 k2 p1 p2 k3``; uv (N, 2) px observations. Returns the refined
    points (n, 3) mm and the residuals (N, 2) px.
    """
    cams = np.hstack([rvecs, tvecs])
    prob = BAProblem(BrownModel(), cams, points, obs_view, obs_point, uv, intrinsics=intrinsics,
                     fixed_cams=np.ones(len(cams), bool))
    res = solve(prob, BAOptions(max_iterations=30))
    return res.points, res.residuals
