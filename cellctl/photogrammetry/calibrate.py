"""Camera calibration from board views: OpenCV's ``calibrateCamera`` with iterative view rejection.

Pure core: views of matched object points (mm) and image points (px) in, a :class:`CameraModel`
with ``rms_px`` and per-view RMS reprojection errors (px) out.  A view is rejected when its RMS
error exceeds both ``reject_factor`` times the median view error and ``reject_floor_px``; the
worst such view is dropped and the calibration repeated, until none is left or only
``min_views`` remain.  With nothing rejected the result is exactly OpenCV's own.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from cellctl.errors import CaptureError
from cellctl.photogrammetry.boards import BoardSpec
from cellctl.photogrammetry.camera_model import CameraModel


@dataclass
class BoardView:
    """One frame's board detection: object points (N, 3) mm and image points (N, 2) px."""

    name: str
    obj: np.ndarray
    img: np.ndarray


@dataclass
class Calibration:
    """Result: the camera, the views used and those rejected (name -> reason)."""

    camera: CameraModel
    used: list[str]
    rejected: dict[str, str] = field(default_factory=dict)
    rvecs: list[np.ndarray] = field(default_factory=list)
    tvecs: list[np.ndarray] = field(default_factory=list)


def detect_board_views(frames: list[tuple[str, np.ndarray]], spec: BoardSpec) -> tuple[list[BoardView], dict[str, str]]:
    """Detect ``spec`` in each (name, grey image); returns the usable views and the failures (name -> reason)."""
    views, failed = [], {}
    for name, gray in frames:
        got = spec.detect(gray)
        if got is None:
            failed[name] = f"no {spec.pattern} board ({spec.rows}x{spec.cols}) found"
            continue
        obj, img = got
        if len(obj) < spec.min_points():
            failed[name] = f"only {len(obj)} board points"
            continue
        views.append(BoardView(name, obj, img))
    return views, failed


def view_errors(views: list[BoardView], camera: CameraModel, rvecs, tvecs) -> np.ndarray:
    """RMS reprojection error (px) of each view."""
    out = []
    for v, r, t in zip(views, rvecs, tvecs):
        uv = camera.project(v.obj, r, t)
        out.append(float(np.sqrt(np.mean(np.sum((uv - v.img) ** 2, axis=1)))))
    return np.asarray(out)


def _calibrate_once(views: list[BoardView], image_size: tuple[int, int], flags: int):
    obj = [v.obj.astype(np.float32).reshape(-1, 1, 3) for v in views]
    img = [v.img.astype(np.float32).reshape(-1, 1, 2) for v in views]
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    try:
        rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, image_size, None, None, flags=flags, criteria=crit)
    except cv2.error as err:
        raise CaptureError(f"calibration failed on views {', '.join(v.name for v in views)}: {err.msg.strip()}") from err
    return float(rms), K, dist.ravel()[:5], [r.ravel() for r in rvecs], [t.ravel() for t in tvecs]


def calibrate_views(views: list[BoardView], image_size: tuple[int, int], flags: int = 0, min_views: int = 4,
                    reject: bool = True, reject_factor: float = 3.0, reject_floor_px: float = 0.5) -> Calibration:
    """Calibrate from ``views`` (image_size (w, h) px); CaptureError if fewer than ``min_views``."""
    if len(views) < min_views:
        names = ", ".join(v.name for v in views) or "none"
        raise CaptureError(f"too few usable calibration views: {len(views)} (need {min_views}; usable: {names})")
    current = list(views)
    rejected: dict[str, str] = {}
    while True:
        rms, K, dist, rvecs, tvecs = _calibrate_once(current, image_size, flags)
        cam = CameraModel(K, dist, image_size, rms)
        errs = view_errors(current, cam, rvecs, tvecs)
        worst = int(np.argmax(errs))
        limit = max(reject_factor * float(np.median(errs)), reject_floor_px)
        if not reject or errs[worst] <= limit or len(current) <= min_views:
            break
        rejected[current[worst].name] = f"reprojection error {errs[worst]:.3f} px > {limit:.3f} px"
        current.pop(worst)
    cam.per_view_errors = {v.name: float(e) for v, e in zip(current, errs)}
    return Calibration(cam, [v.name for v in current], rejected, rvecs, tvecs)


RELEASE_MIN_VIEWS = 10   # fewer cannot tell board errors from intrinsics (6 Kinect views: fx 683 px released, 615 not)


def refine_circle_views(cal: Calibration, views: list[BoardView], grays: dict[str, np.ndarray], spec: BoardSpec,
                        image_size: tuple[int, int]) -> tuple[Calibration, dict]:
    """Refine a circle-grid calibration (:mod:`calib_refine`): perspective-correct centres re-located in
    each view rectified to the board, and (when every view labels the dots alike and at least
    ``RELEASE_MIN_VIEWS`` views are used) the board released.

    ``cal`` is OpenCV's calibration of ``views``; only its used views are refined.  Returns the
    refined calibration (its ``rms_px`` is the refined model's error against the refined points,
    original pixels) and a summary for ``camera.json``.
    """
    from cellctl.photogrammetry.calib_refine import refine_calibration
    from cellctl.photogrammetry.circle_refine import canonical_labelling

    used = [v for v in views if v.name in set(cal.used)]
    imgs = [v.img for v in used]
    gray = [grays[v.name] for v in used]
    if spec.pattern == "acircles":
        release = True                                         # the asymmetric grid has one labelling
    else:
        relabelled = canonical_labelling(gray, imgs, spec.rows, spec.cols)
        release = relabelled is not None                       # a symmetric grid needs its marked dot
        imgs = relabelled if release else imgs
    obj = spec.object_points()
    release = release and len(used) >= RELEASE_MIN_VIEWS
    fixed = (0, spec.cols - 1, len(obj) - 1)
    ref = refine_calibration(gray, obj, imgs, image_size, fixed, release=release)
    cam = CameraModel(ref.K, ref.dist, image_size, ref.rms_px)
    cam.per_view_errors = {v.name: e for v, e in zip(used, ref.per_view_px)}
    info = {"method": "rectified re-detection (Datta et al. 2009)" + (", board released" if release else ""),
            "opencv_rms_px": cal.camera.rms_px, "rounds": ref.rounds, "board_released": release,
            "centres_refined": ref.n_refined, "centres": len(obj) * len(used),
            "board_points_mm": ref.board.tolist(),
            "board_max_deviation_mm": float(np.abs(ref.board - obj).max())}
    return Calibration(cam, [v.name for v in used], dict(cal.rejected), ref.rvecs, ref.tvecs), info
