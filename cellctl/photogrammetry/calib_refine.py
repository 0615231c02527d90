"""Iterative refinement of a circle-grid calibration (Datta, Kim & Kanade, 2009) with the board released.

Start from OpenCV's calibration on OpenCV's detections; then repeat: with the current camera,
poses and board, re-locate every centre in the view rectified to the board plane
(:mod:`circle_refine`, perspective- and distortion-correct), and solve intrinsics, poses and the
board's point positions again on those points (:mod:`board_bundle`), until the points move less
than ``tol_px``.  The reported RMS is measured honestly: the final model's reprojection error
against the final refined points, in the original image's pixels.

:func:`held_out_error` is the check that the gain is not overfitting: calibrate without a view,
then fit only that view's pose (re-locating its centres with the model that never saw it) and
measure its reprojection error.

Units: board mm, image px.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cellctl.photogrammetry.board_bundle import adjust, fit_pose, rms_of
from cellctl.photogrammetry.camera_model import CameraModel
from cellctl.photogrammetry.circle_refine import RefineParams, refine_view


@dataclass
class RefinedCalibration:
    """The refined camera (K, dist), poses, board points (N, 3) mm, refined image points per view (N, 2) px,
    RMS px over all points, per-view RMS px, rounds run and the number of centres refined in the last round."""

    K: np.ndarray
    dist: np.ndarray
    rvecs: list[np.ndarray]
    tvecs: list[np.ndarray]
    board: np.ndarray
    points: list[np.ndarray]
    rms_px: float
    per_view_px: list[float]
    rounds: int
    n_refined: int


def opencv_calibration(obj: np.ndarray, imgs: list[np.ndarray], image_size: tuple[int, int], flags: int = 0):
    """``cv2.calibrateCamera`` run to convergence: rms px, K, dist (5,), rvecs, tvecs."""
    o = [np.asarray(obj, np.float32).reshape(-1, 1, 3)] * len(imgs)
    i = [np.asarray(p, np.float32).reshape(-1, 1, 2) for p in imgs]
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    rms, K, dist, rv, tv = cv2.calibrateCamera(o, i, image_size, None, None, flags=flags, criteria=crit)
    return float(rms), K, dist.ravel()[:5], [r.ravel() for r in rv], [t.ravel() for t in tv]


def refine_calibration(grays: list[np.ndarray], obj: np.ndarray, imgs: list[np.ndarray],
                       image_size: tuple[int, int], fixed: tuple[int, int, int], release: bool = True,
                       rounds: int = 6, tol_px: float = 5e-3,
                       params: RefineParams = RefineParams()) -> RefinedCalibration:
    """Refine a full-grid calibration: grey images, nominal board ``obj`` (N, 3) mm, detections per view (N, 2) px.

    Every view must show every point in one consistent labelling (so the board can be
    released); ``fixed`` are the three board points that keep the datum.
    """
    _, K, dist, rvecs, tvecs = opencv_calibration(obj, imgs, image_size)
    board = np.asarray(obj, float).copy()
    current = [np.asarray(p, float) for p in imgs]
    n_ok = 0
    done = 0
    for done in range(1, rounds + 1):
        cam = CameraModel(K, dist, image_size)
        new, n_ok = [], 0
        for g, p0, rv, tv in zip(grays, imgs, rvecs, tvecs):
            uv, ok = refine_view(g, cam, rv, tv, board, p0, params)
            new.append(uv)
            n_ok += int(ok.sum())
        change = max(float(np.abs(a - b).max()) for a, b in zip(new, current))
        current = new
        res = adjust(board, current, K, dist, rvecs, tvecs, release=release, fixed=fixed)
        K, dist, rvecs, tvecs, board = res.K, res.dist, res.rvecs, res.tvecs, res.board
        if change < tol_px:
            break
    per_view = [rms_of(board, p, K, dist, r, t) for p, r, t in zip(current, rvecs, tvecs)]
    rms = float(np.sqrt(np.mean(np.square(per_view))))
    return RefinedCalibration(K, dist, rvecs, tvecs, board, current, rms, per_view, done, n_ok)


def relocate_view(gray: np.ndarray, board: np.ndarray, img: np.ndarray, K: np.ndarray, dist: np.ndarray,
                  image_size: tuple[int, int], rounds: int = 3,
                  params: RefineParams = RefineParams()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A new view under a fixed camera: its pose and refined centres (rvec, tvec, (N, 2) px)."""
    rv, tv = fit_pose(board, img, K, dist)
    cam = CameraModel(K, dist, image_size)
    pts = np.asarray(img, float)
    for _ in range(rounds):
        pts, _ = refine_view(gray, cam, rv, tv, board, img, params)
        rv, tv = fit_pose(board, pts, K, dist)
    return rv, tv, pts


def held_out_error(grays, obj, imgs, image_size, fixed, method: str = "refined", release: bool = True,
                   params: RefineParams = RefineParams(), views: list[int] | None = None) -> list[float]:
    """Leave-one-view-out reprojection RMS px per view (of ``views``, default all).

    ``method`` "opencv": ``cv2.calibrateCamera`` on the other views' detections, the held-out
    view's pose fitted to its own detections; "refined": :func:`refine_calibration` on the
    others, the held-out view's centres re-located with that model (:func:`relocate_view`).
    """
    out = []
    for k in (range(len(imgs)) if views is None else views):
        keep = [i for i in range(len(imgs)) if i != k]
        if method == "opencv":
            _, K, dist, _, _ = opencv_calibration(obj, [imgs[i] for i in keep], image_size)
            rv, tv = fit_pose(obj, imgs[k], K, dist)
            out.append(rms_of(obj, imgs[k], K, dist, rv, tv))
            continue
        cal = refine_calibration([grays[i] for i in keep], obj, [imgs[i] for i in keep], image_size, fixed,
                                 release=release, params=params)
        rv, tv, pts = relocate_view(grays[k], cal.board, imgs[k], cal.K, cal.dist, image_size, params=params)
        out.append(rms_of(cal.board, pts, cal.K, cal.dist, rv, tv))
    return out
