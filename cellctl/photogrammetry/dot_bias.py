"""The perspective bias of projected-dot centroids, and its correction.

A projected dot is a disc of radius ``r`` mm in the base plate's x, y (the projector shines
straight down) lifted onto the part's surface.  Its image is not centred on the image of its
centre: the near half of a tilted disc is imaged larger than the far half, lens distortion
stretches one side, and on a curved surface the lifted disc is not flat.  The shift grows with
(r / distance)^2 and the tilt: a few hundredths of a pixel at 3072x2048, as large as the
centroid noise, and the same sign in every view of a dot, so it biases the point and makes the
covariance optimistic.

:func:`centroid_offsets` predicts, for each observation, the intensity centroid of the dot's
image minus the projection of its centre: the disc is sampled on a polar grid, lifted onto the
local surface (a quadric fitted to the neighbouring reconstructed dots, :func:`local_surfaces`),
projected through the camera, and weighted by its image area and its brightness (proportional
to n_z).  Subtracting the offsets from the detected centroids gives the images of the centres.

Units: mm, px.
"""

from __future__ import annotations

import cv2
import numpy as np


def local_surfaces(points: np.ndarray, reach: float = 1.7, tol: float = 0.3) -> np.ndarray:
    """Per point the local height field's derivatives (n, 5): z_x, z_y, z_xx, z_xy, z_yy (mm^-1 for the last three).

    Among the neighbours within ``reach`` times the median nearest-dot spacing, the plane through
    the point and two neighbours that most others lie on picks the point's
    own surface (within ``tol`` pitches; across an edge the others are on another one); a quadric z(x, y) is then fitted
    to those neighbours (the plane when fewer than 6).  Flat where fewer than 2 neighbours agree.
    """
    p = np.asarray(points, float)
    n = len(p)
    out = np.zeros((n, 5))
    if n < 3:
        return out
    d = np.linalg.norm(p[:, None, :2] - p[None, :, :2], axis=2)
    np.fill_diagonal(d, np.inf)
    pitch = float(np.median(d.min(axis=1)))
    tol_mm = tol * pitch
    for i in range(n):
        nb = np.flatnonzero(d[i] < reach * pitch)
        if len(nb) < 2:
            continue
        rel = p[nb] - p[i]
        ja, jb = np.triu_indices(len(nb), 1)
        nrm = np.cross(rel[ja], rel[jb])
        ok = np.abs(nrm[:, 2]) > 1e-9
        if not ok.any():
            continue
        nrm = nrm[ok] / np.linalg.norm(nrm[ok], axis=1, keepdims=True)
        support = (np.abs(rel @ nrm.T) < tol_mm).sum(axis=0)
        best = nrm[int(np.argmax(support))]
        inl = np.abs(rel @ best) < tol_mm
        dx, dy, dz = rel[inl, 0], rel[inl, 1], rel[inl, 2]
        if inl.sum() >= 6:
            a = np.c_[dx, dy, 0.5 * dx * dx, dx * dy, 0.5 * dy * dy]
        else:
            a = np.c_[dx, dy]
        coef, *_ = np.linalg.lstsq(a, dz, rcond=None)
        out[i, :len(coef)] = coef
    return out


def centroid_offsets(points: np.ndarray, surf: np.ndarray, radius_mm: float, rvecs: np.ndarray, tvecs: np.ndarray,
                     K: np.ndarray, dist: np.ndarray, obs_view: np.ndarray, obs_point: np.ndarray,
                     n_rho: int = 6, n_theta: int = 24) -> np.ndarray:
    """Image centroid minus image of the centre (N, 2) px for each observation (view, point)."""
    obs_view, obs_point = np.asarray(obs_view, np.intp), np.asarray(obs_point, np.intp)
    out = np.zeros((len(obs_view), 2))
    rho = radius_mm * (np.arange(n_rho) + 0.5) / n_rho
    th = 2 * np.pi * np.arange(n_theta) / n_theta
    dx = (rho[:, None] * np.cos(th)[None, :]).ravel()
    dy = (rho[:, None] * np.sin(th)[None, :]).ravel()
    for v in np.unique(obs_view):
        sel = np.flatnonzero(obs_view == v)
        pi = obs_point[sel]
        c, s = points[pi], surf[pi]
        zx, zy, zxx, zxy, zyy = (s[:, k, None] for k in range(5))
        z = c[:, 2, None] + zx * dx + zy * dy + 0.5 * zxx * dx * dx + zxy * dx * dy + 0.5 * zyy * dy * dy
        gx, gy = zx + zxx * dx + zxy * dy, zy + zxy * dx + zyy * dy
        nz = 1.0 / np.sqrt(1.0 + gx * gx + gy * gy)
        xyz = np.stack([c[:, 0, None] + dx, c[:, 1, None] + dy, z], axis=2).reshape(-1, 3)
        allp = np.vstack([xyz, c])
        uv = cv2.projectPoints(allp, np.asarray(rvecs[v], float), np.asarray(tvecs[v], float), K, dist)[0].reshape(-1, 2)
        centre = uv[len(xyz):]
        grid = uv[:len(xyz)].reshape(len(sel), n_rho, n_theta, 2)
        d_rho = np.gradient(grid, axis=1)
        d_th = (np.roll(grid, -1, axis=2) - np.roll(grid, 1, axis=2)) / 2
        area = np.abs(d_rho[..., 0] * d_th[..., 1] - d_rho[..., 1] * d_th[..., 0])
        w = area * nz.reshape(len(sel), n_rho, n_theta)
        cen = np.einsum("nrt,nrtk->nk", w, grid) / w.sum(axis=(1, 2))[:, None]
        out[sel] = cen - centre
    return out
