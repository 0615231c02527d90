"""The camera model of the cell: pinhole intrinsics plus OpenCV's Brown distortion (k1 k2 p1 p2 k3).

``K`` is the 3x3 intrinsic matrix (fx, fy, cx, cy in px), ``dist`` the five OpenCV coefficients
(dimensionless), ``image_size`` (width, height) px.  ``camera.json`` stores these plus the
calibration's ``rms_px`` and ``per_view_errors`` (frame name -> RMS reprojection error, px).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field

import cv2
import numpy as np

from cellctl.errors import CaptureError
from cellctl.fsio import atomic_write_text


@dataclass
class CameraModel:
    """Intrinsics ``K`` (3, 3) px, distortion ``dist`` (5,) OpenCV order, ``image_size`` (w, h) px."""

    K: np.ndarray
    dist: np.ndarray
    image_size: tuple[int, int]
    rms_px: float | None = None
    per_view_errors: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.K = np.asarray(self.K, dtype=float).reshape(3, 3)
        d = np.zeros(5)
        src = np.asarray(self.dist, dtype=float).ravel()
        d[: min(5, src.size)] = src[:5]
        self.dist = d
        self.image_size = (int(self.image_size[0]), int(self.image_size[1]))

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    def project(self, points: np.ndarray, rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
        """Image points (N, 2) px of world points (N, 3) mm under the world->camera pose (rvec rad, tvec mm)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if pts.size == 0:
            return np.zeros((0, 2))
        uv, _ = cv2.projectPoints(pts, np.asarray(rvec, float).reshape(3, 1), np.asarray(tvec, float).reshape(3, 1),
                                  self.K, self.dist)
        return uv.reshape(-1, 2)

    def undistort(self, uv: np.ndarray) -> np.ndarray:
        """Normalised undistorted coordinates (N, 2) (x/z, y/z) of image points (N, 2) px."""
        pts = np.asarray(uv, dtype=np.float64).reshape(-1, 1, 2)
        if pts.size == 0:
            return np.zeros((0, 2))
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
        return cv2.undistortPoints(pts, self.K, self.dist, None, None, None, crit).reshape(-1, 2)

    def scaled(self, image_size: tuple[int, int]) -> "CameraModel":
        """The same lens at another sensor resolution (K scaled, distortion unchanged)."""
        sx = image_size[0] / self.image_size[0]
        sy = image_size[1] / self.image_size[1]
        k = self.K.copy()
        k[0, 0] *= sx
        k[0, 2] = (k[0, 2] + 0.5) * sx - 0.5
        k[1, 1] *= sy
        k[1, 2] = (k[1, 2] + 0.5) * sy - 0.5
        return CameraModel(k, self.dist.copy(), image_size)

    def to_json(self) -> dict:
        """The ``camera.json`` document."""
        doc: dict = {
            "model": "opencv-brown",
            "K": self.K.tolist(),
            "dist": self.dist.tolist(),
            "dist_names": ["k1", "k2", "p1", "p2", "k3"],
            "image_size": list(self.image_size),
            "rms_px": self.rms_px,
            "per_view_errors": {k: float(v) for k, v in self.per_view_errors.items()},
        }
        return doc


def save_camera(camera: CameraModel, path: str | os.PathLike[str], extra: dict | None = None) -> None:
    """Write ``camera.json`` atomically; ``extra`` keys (e.g. rejected views) are added to the document."""
    doc = camera.to_json()
    if extra:
        doc.update(extra)
    atomic_write_text(path, json.dumps(doc, indent=1) + "\n")


def camera_from_json(doc: dict, where: str = "camera.json") -> CameraModel:
    """Parse a ``camera.json`` document; CaptureError naming ``where`` if malformed."""
    try:
        K = np.asarray(doc["K"], dtype=float)
        if K.shape != (3, 3):
            raise ValueError(f"K has shape {K.shape}, expected (3, 3)")
        dist = np.asarray(doc["dist"], dtype=float).ravel()
        if dist.size not in (4, 5):
            raise ValueError(f"dist has {dist.size} coefficients, expected 5 (k1 k2 p1 p2 k3)")
        size = tuple(int(v) for v in doc["image_size"])
        if len(size) != 2 or min(size) <= 0:
            raise ValueError(f"image_size {size} is not (width, height)")
        rms = doc.get("rms_px")
        pve = {str(k): float(v) for k, v in (doc.get("per_view_errors") or {}).items()}
    except (KeyError, TypeError, ValueError) as err:
        raise CaptureError(f"{where}: not a valid camera description ({err})") from err
    if not all(math.isfinite(v) for v in K.ravel()) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise CaptureError(f"{where}: K must hold finite positive focal lengths")
    return CameraModel(K, dist, size, None if rms is None else float(rms), pve)  # type: ignore[arg-type]


def load_camera(path: str | os.PathLike[str]) -> CameraModel:
    """Read ``camera.json``; CaptureError naming the file if missing or malformed."""
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except FileNotFoundError as err:
        raise CaptureError(f"{path}: camera description not found") from err
    except (OSError, json.JSONDecodeError) as err:
        raise CaptureError(f"{path}: unreadable camera description ({err})") from err
    return camera_from_json(doc, where=str(path))
