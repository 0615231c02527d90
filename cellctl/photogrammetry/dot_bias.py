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
:func:`image_areas` and :func:`dot_radius` measure the dots' radius from their image areas.

:func:`foreshortening_precisions` gives each observation's relative centroid precision from
the dot's foreshortening in that view (a steeply seen dot is a thin ellipse, its centroid
noisier along the long axis).

Units: mm, px.
"""

from __future__ import annotations

import cv2
import numpy as np

from cellctl.photogrammetry.rotation import rotation_matrices


def local_surfaces(points: np.ndarray, reach: float = 1.7, tol: float = 0.3,
                   plate_mm: float | None = 0.5) -> np.ndarray:
    """Per point the local height field's derivatives (n, 5): z_x, z_y, z_xx, z_xy, z_yy (mm^-1 for the last three).

    A point within ``plate_mm`` of z = 0 lies on the base plate (the datum plane of the base frame):
    flat, whatever its neighbours (None: no such rule).  For the others, among the neighbours
    off the plate within ``reach`` times the median nearest-dot spacing, the plane through the
    point and two neighbours that most others lie on picks the point's own surface (within ``tol``
    pitches; across an edge the others are on another one); a quadric z(x, y) is then fitted to
    those neighbours when there are 6 or more that determine it (:data:`QUADRIC_MIN_CONDITION`: an
    edge target with one row of dots beside it and its row neighbours has its neighbours at two
    offsets across the rim only, where the slope and the curvature across it trade off freely).  A
    point without (near a rim, where the neighbours are all on one side) takes the quadric of the
    nearest point that has one and predicts its height within ``tol`` pitches (the same surface;
    within ``2 x reach`` pitches: a corner target's neighbours are its row's), carried over to it;
    failing that, one of equal curvature in x and y with 3 to 5 neighbours, the plane with 2.  Flat
    where fewer than 2 neighbours agree.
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
    plate = np.abs(p[:, 2]) <= plate_mm if plate_mm is not None else np.zeros(n, bool)
    full = np.zeros(n, bool)
    same: dict[int, np.ndarray] = {}
    for i in np.flatnonzero(~plate):
        nb = np.flatnonzero((d[i] < reach * pitch) & ~plate)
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
        same[int(i)] = nb[inl]
        dx, dy, dz = rel[inl, 0], rel[inl, 1], rel[inl, 2]
        quad = np.c_[dx, dy, 0.5 * dx * dx, dx * dy, 0.5 * dy * dy] if inl.sum() >= 6 else None
        if quad is not None and _determines(quad, pitch):
            a = quad
            full[i] = True
        elif inl.sum() >= 3:
            a = np.c_[dx, dy, 0.5 * (dx * dx + dy * dy)]
        else:
            a = np.c_[dx, dy]
        coef, *_ = np.linalg.lstsq(a, dz, rcond=None)
        if len(coef) == 3:
            coef = np.r_[coef, 0.0, coef[2]]
        out[i, :len(coef)] = coef
    fitted = out.copy()
    for i in same:               # near a rim: the nearest quadric of its surface, evaluated here
        if full[i]:
            continue
        cand = np.flatnonzero(full & (d[i] < 2 * reach * pitch))
        for j in cand[np.argsort(d[i, cand])]:
            dx, dy = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1]
            zx, zy, zxx, zxy, zyy = fitted[j]
            if abs(p[j, 2] + zx * dx + zy * dy + 0.5 * zxx * dx * dx + zxy * dx * dy + 0.5 * zyy * dy * dy
                   - p[i, 2]) < tol_mm:
                out[i] = [zx + zxx * dx + zxy * dy, zy + zxy * dx + zyy * dy, zxx, zxy, zyy]
                break
    return out


#: a quadric is fitted to a point's neighbours only when they determine it: the smallest singular value
#: of the design (offsets in pitches) at least this fraction of the largest (a grid's inner dot: 0.2-0.3;
#: neighbours at only two offsets across a rim: 0)
QUADRIC_MIN_CONDITION = 0.05


def _determines(design: np.ndarray, pitch: float) -> bool:
    """Whether the quadric design (k, 5) (columns dx, dy, dx^2/2, dx dy, dy^2/2 in mm) is well determined."""
    scale = np.array([pitch, pitch, pitch ** 2, pitch ** 2, pitch ** 2])
    sv = np.linalg.svd(design / scale, compute_uv=False)
    return bool(sv[-1] >= QUADRIC_MIN_CONDITION * sv[0])


def _disc_images(points: np.ndarray, surf: np.ndarray, radius_mm: float, rvecs: np.ndarray, tvecs: np.ndarray,
                 K: np.ndarray, dist: np.ndarray, obs_view: np.ndarray, obs_point: np.ndarray, n_rho: int,
                 n_theta: int):
    """Per view: the observations ``sel``, the disc's polar grid in the image (n, n_rho, n_theta, 2) px,
    each cell's image area px^2 and n_z, and the image of the centre (n, 2) px."""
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
        grid = uv[:len(xyz)].reshape(len(sel), n_rho, n_theta, 2)
        d_rho = np.gradient(grid, axis=1)
        d_th = (np.roll(grid, -1, axis=2) - np.roll(grid, 1, axis=2)) / 2
        # the central difference over +-dth is sin(dth) / dth of the derivative along the circle
        step = 2 * np.pi / n_theta
        area = np.abs(d_rho[..., 0] * d_th[..., 1] - d_rho[..., 1] * d_th[..., 0]) * (step / np.sin(step))
        yield sel, grid, area, nz.reshape(len(sel), n_rho, n_theta), uv[len(xyz):]


def centroid_offsets(points: np.ndarray, surf: np.ndarray, radius_mm: float, rvecs: np.ndarray, tvecs: np.ndarray,
                     K: np.ndarray, dist: np.ndarray, obs_view: np.ndarray, obs_point: np.ndarray,
                     n_rho: int = 6, n_theta: int = 24) -> np.ndarray:
    """Image centroid minus image of the centre (N, 2) px for each observation (view, point)."""
    obs_view, obs_point = np.asarray(obs_view, np.intp), np.asarray(obs_point, np.intp)
    out = np.zeros((len(obs_view), 2))
    for sel, grid, area, nz, centre in _disc_images(points, surf, radius_mm, rvecs, tvecs, K, dist, obs_view,
                                                    obs_point, n_rho, n_theta):
        w = area * nz
        out[sel] = np.einsum("nrt,nrtk->nk", w, grid) / w.sum(axis=(1, 2))[:, None] - centre
    return out


def image_areas(points: np.ndarray, surf: np.ndarray, radius_mm: float, rvecs: np.ndarray, tvecs: np.ndarray,
                K: np.ndarray, dist: np.ndarray, obs_view: np.ndarray, obs_point: np.ndarray,
                n_rho: int = 6, n_theta: int = 24) -> np.ndarray:
    """Image area (N,) px^2 of each observed dot, a disc of ``radius_mm`` on its local surface."""
    obs_view, obs_point = np.asarray(obs_view, np.intp), np.asarray(obs_point, np.intp)
    out = np.zeros(len(obs_view))
    for sel, _, area, _, _ in _disc_images(points, surf, radius_mm, rvecs, tvecs, K, dist, obs_view, obs_point,
                                           n_rho, n_theta):
        out[sel] = area.sum(axis=(1, 2))
    return out


def dot_radius(areas_px: np.ndarray, unit_areas_px: np.ndarray) -> float | None:
    """The projected dots' radius mm from their measured image areas (N,) px^2 (half-maximum regions)
    and the image areas (N,) px^2 a 1 mm disc would have there: the median of ``sqrt(area / unit)``
    (robust to dots cut or merged); None without usable observations."""
    a, u = np.asarray(areas_px, float), np.asarray(unit_areas_px, float)
    ok = np.isfinite(a) & (a > 0) & (u > 0)
    return float(np.median(np.sqrt(a[ok] / u[ok]))) if ok.sum() >= 5 else None


def foreshortening_precisions(points: np.ndarray, surf: np.ndarray, rvecs: np.ndarray, tvecs: np.ndarray,
                              obs_view: np.ndarray, obs_point: np.ndarray, min_cos: float = 0.1) -> np.ndarray:
    """Relative centroid precision (N,) of each observation of a dot seen at incidence theta.

    A dot seen at incidence theta (between its surface normal and the line of sight) is an ellipse
    of axes a and a cos(theta).  With the same flux per pixel and pixel noise, the intensity
    centroid's variance along an axis of half-length a_k is ``sigma_n^2 a_k^2 / (4 pi a b I^2)``:
    ``1 / cos`` times the face-on variance along the major axis, ``cos`` times it along the minor.
    The mean of the two, ``sqrt((1 / cos + cos) / 2)``, is the relative standard deviation (1 face-on);
    the scale is the dot group's variance component.  ``surf`` from :func:`local_surfaces`.
    """
    p = np.asarray(points, float)
    nrm = np.column_stack([-surf[:, 0], -surf[:, 1], np.ones(len(p))])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    rot = rotation_matrices(np.asarray(rvecs, float))
    centres = -np.einsum("nji,nj->ni", rot, np.asarray(tvecs, float))
    obs_view, obs_point = np.asarray(obs_view, np.intp), np.asarray(obs_point, np.intp)
    sight = centres[obs_view] - p[obs_point]
    sight /= np.linalg.norm(sight, axis=1, keepdims=True)
    c = np.clip(np.abs(np.einsum("ij,ij->i", sight, nrm[obs_point])), min_cos, 1.0)
    return np.sqrt((1.0 / c + c) / 2.0)
