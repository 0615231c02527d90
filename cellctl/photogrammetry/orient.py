"""Orientation of each view from the base plate's coded targets.

* :func:`marker_centres` — the image of each marker's centre, found as the intersection of the
  detected quad's diagonals in undistorted coordinates (a projective invariant), then
  re-distorted to px. Corner refinement tends to pull all four corners inward along the
  diagonals by a fraction of a pixel; the diagonals' intersection is insensitive to that, so
  the centres are the control observations of the bundle adjustment.
* :func:`pose_from_markers` — world->camera pose (rvec rad, tvec mm) by PnP on the markers'
  corners (SQPnP, Levenberg-Marquardt refinement, markers that disagree dropped and the
  pose solved again).
* :func:`check_network` — refuses networks that cannot fix 3D points: too few views, all views
  from one place, or (three or more views) all camera centres on one line.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cellctl.errors import CaptureError, GeometryError
from cellctl.photogrammetry.camera_model import CameraModel
from cellctl.photogrammetry.plate import BasePlate


@dataclass(frozen=True)
class ViewPose:
    """A view's world->camera pose: rvec (3,) rad, tvec (3,) mm; PnP RMS px over its corner inliers."""

    name: str
    rvec: np.ndarray
    tvec: np.ndarray
    rms_px: float
    n_markers: int

    @property
    def centre(self) -> np.ndarray:
        """Camera centre in the base-plate frame, mm."""
        r, _ = cv2.Rodrigues(self.rvec)
        return -r.T @ self.tvec


def _distort(xn: np.ndarray, cam: CameraModel) -> np.ndarray:
    """Pixel positions (N, 2) of normalised undistorted coordinates (N, 2)."""
    pts = np.column_stack([xn, np.ones(len(xn))])
    uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    return uv.reshape(-1, 2)


def marker_centres(quads: np.ndarray, cam: CameraModel) -> np.ndarray:
    """Image positions (M, 2) px of the centres of markers whose corners are ``quads`` (M, 4, 2) px."""
    if len(quads) == 0:
        return np.zeros((0, 2))
    xn = cam.undistort(quads.reshape(-1, 2)).reshape(-1, 4, 2)
    h = np.concatenate([xn, np.ones(xn.shape[:2] + (1,))], axis=2)
    c = np.cross(np.cross(h[:, 0], h[:, 2]), np.cross(h[:, 1], h[:, 3]))
    return _distort(c[:, :2] / c[:, 2:3], cam)


def pose_from_markers(name: str, markers: dict[int, np.ndarray], plate: BasePlate, cam: CameraModel,
                      min_markers: int = 4, ransac_px: float = 4.0) -> ViewPose:
    """PnP pose of view ``name`` from its detected markers (id -> (4, 2) px corners).

    CaptureError naming the view when fewer than ``min_markers`` plate markers are visible or
    the PnP fails.
    """
    ids = [i for i in sorted(markers) if i in plate.markers]
    if len(ids) < min_markers:
        what = "no coded targets" if not ids else f"only {len(ids)} coded target(s)"
        raise CaptureError(f"{name}: {what} of the base plate visible (need {min_markers})")
    obj = np.concatenate([plate.markers[i] for i in ids]).astype(np.float64)
    img = np.concatenate([markers[i] for i in ids]).astype(np.float64)
    keep = np.ones(len(ids), bool)
    rvec = tvec = None
    for _ in range(4):  # all corners, then drop markers that disagree (mis-read ids) and repeat
        sel = np.repeat(keep, 4)
        try:
            ok, rvec, tvec = cv2.solvePnP(obj[sel], img[sel], cam.K, cam.dist, flags=cv2.SOLVEPNP_SQPNP)
            if ok:
                rvec, tvec = cv2.solvePnPRefineLM(obj[sel], img[sel], cam.K, cam.dist, rvec, tvec)
        except cv2.error as err:
            raise CaptureError(f"{name}: PnP on the coded targets failed ({err.msg.strip()})") from err
        if not ok:
            raise CaptureError(f"{name}: the coded targets give no camera pose (PnP failed)")
        proj, _ = cv2.projectPoints(obj, rvec, tvec, cam.K, cam.dist)
        err_m = np.linalg.norm(proj.reshape(-1, 2) - img, axis=1).reshape(-1, 4).max(axis=1)
        limit = max(ransac_px, 5.0 * float(np.median(err_m[keep])))
        bad = keep & (err_m > limit)
        if not bad.any():
            break
        keep &= ~bad
        if keep.sum() < min_markers:
            raise CaptureError(f"{name}: the coded targets give no consistent camera pose "
                               f"(markers {[ids[k] for k in np.flatnonzero(~keep)]} disagree)")
    inl = np.flatnonzero(np.repeat(keep, 4))
    proj, _ = cv2.projectPoints(obj[inl], rvec, tvec, cam.K, cam.dist)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img[inl]) ** 2, axis=1))))
    r, _ = cv2.Rodrigues(rvec)
    if np.median((obj[inl] @ r.T + tvec.ravel())[:, 2]) <= 0:
        raise CaptureError(f"{name}: PnP put the base plate behind the camera")
    return ViewPose(name, rvec.ravel(), tvec.ravel(), rms, int(keep.sum()))


def check_network(poses: list[ViewPose], min_views: int = 3, line_ratio: float = 0.02,
                  min_baseline: float = 0.05) -> None:
    """GeometryError / CaptureError when the oriented views cannot triangulate reliably.

    Needs at least ``min_views`` views; refuses camera centres that all coincide (the largest
    baseline below ``min_baseline`` of the distance to the base plate's origin) and, with three
    or more views, centres that lie on one line (the second singular value of the centred centres
    below ``line_ratio`` of the first).
    """
    names = ", ".join(p.name for p in poses) or "none"
    if len(poses) < min_views:
        raise CaptureError(f"too few oriented views: {len(poses)} (need {min_views}; oriented: {names})")
    centres = np.array([p.centre for p in poses])
    reach = float(np.median(np.linalg.norm(centres, axis=1)))
    spread = centres - centres.mean(axis=0)
    s = np.linalg.svd(spread, compute_uv=False)
    baseline = float(np.max(np.linalg.norm(centres[:, None] - centres[None], axis=2)))
    if baseline < min_baseline * reach:
        raise GeometryError(f"degenerate network: the views {names} are all taken from about one place "
                            f"(largest baseline {baseline:.1f} mm at {reach:.0f} mm)")
    if len(poses) >= 3 and s[1] < line_ratio * s[0]:
        raise GeometryError(f"degenerate network: the camera centres of {names} lie on one line "
                            f"(spread {s[1]:.1f} mm across vs {s[0]:.1f} mm along)")
