"""Calibration boards: ChArUco, chessboard, symmetric and asymmetric circle grids.

A :class:`BoardSpec` is what ``board.json`` holds.  ``rows``/``cols`` mean: ChArUco — squares
(``cols`` along x); chessboard — inner corners; circles/acircles — circles per column/row as in
OpenCV's ``patternSize = (cols, rows)``.  Board frame: origin at the board's top-left, x right,
y down, z into the board; mm.  Detection returns matched object points (N, 3) mm and image points
(N, 2) px, ready for ``cv2.calibrateCamera``.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from cellctl.errors import CaptureError
from cellctl.fsio import atomic_write_text

PATTERNS = ("charuco", "chessboard", "circles", "acircles")


@dataclass(frozen=True)
class BoardSpec:
    """pattern; rows, cols (see module doc); square_mm: square side or circle spacing, mm;
    marker_mm: ArUco marker side (ChArUco) or circle diameter (circle grids), mm; dictionary: ArUco name."""

    pattern: str = "charuco"
    rows: int = 9
    cols: int = 12
    square_mm: float = 40.0
    marker_mm: float = 30.0
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        if self.pattern not in PATTERNS:
            raise CaptureError(f"unknown calibration pattern {self.pattern!r} (choose from {', '.join(PATTERNS)})")
        if self.rows < 2 or self.cols < 2 or self.square_mm <= 0:
            raise CaptureError(f"calibration board {self.rows}x{self.cols} of {self.square_mm} mm is not usable")

    def extent_mm(self) -> tuple[float, float]:
        """Printed pattern width and height, mm (without the white margin)."""
        s = self.square_mm
        if self.pattern == "charuco":
            return self.cols * s, self.rows * s
        if self.pattern == "chessboard":
            return (self.cols + 1) * s, (self.rows + 1) * s
        if self.pattern == "circles":
            return (self.cols - 1) * s, (self.rows - 1) * s
        return (2 * (self.cols - 1) + 1) * s, (self.rows - 1) * s

    def object_points(self) -> np.ndarray:
        """All pattern points (N, 3) mm in OpenCV's detection order (ChArUco: by corner id)."""
        s = self.square_mm
        if self.pattern == "charuco":
            return np.asarray(self.charuco_board().getChessboardCorners(), dtype=np.float64).reshape(-1, 3)
        pts = []
        for i in range(self.rows):
            for j in range(self.cols):
                if self.pattern == "chessboard":
                    pts.append(((j + 1) * s, (i + 1) * s, 0.0))
                elif self.pattern == "circles":
                    pts.append((j * s, i * s, 0.0))
                else:
                    pts.append(((2 * j + i % 2) * s, i * s, 0.0))
        return np.asarray(pts, dtype=np.float64)

    def charuco_board(self) -> cv2.aruco.CharucoBoard:
        dic = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.cols, self.rows), self.square_mm, self.marker_mm, dic)

    def min_points(self) -> int:
        """Fewest points a view needs to be used for calibration."""
        return 8 if self.pattern == "charuco" else self.rows * self.cols

    def detect(self, gray: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Object points (N, 3) mm and image points (N, 2) px of the board in ``gray``; None if not found."""
        if self.pattern == "charuco":
            det = cv2.aruco.CharucoDetector(self.charuco_board())
            ch_corners, ch_ids, _, _ = det.detectBoard(gray)
            if ch_ids is None or len(ch_ids) < self.min_points():
                return None
            obj = self.object_points()[ch_ids.ravel()]
            return obj, ch_corners.reshape(-1, 2).astype(np.float64)
        size = (self.cols, self.rows)
        if self.pattern == "chessboard":
            corners, _ = find_chessboard(gray, size, self.object_points())
            ok = corners is not None
        else:
            flags = cv2.CALIB_CB_SYMMETRIC_GRID if self.pattern == "circles" else cv2.CALIB_CB_ASYMMETRIC_GRID
            ok, corners = cv2.findCirclesGrid(gray, size, flags=flags | cv2.CALIB_CB_CLUSTERING)
            if not ok:
                ok, corners = cv2.findCirclesGrid(gray, size, flags=flags)
        if not ok or corners is None:
            return None
        return self.object_points(), corners.reshape(-1, 2).astype(np.float64)

    def to_json(self) -> dict:
        return {**asdict(self), "units": "mm"}


def grid_fit_rms(img: np.ndarray, obj: np.ndarray) -> float:
    """RMS px of ``img`` (N, 2) about a smooth map of the board points ``obj`` (N, 3): a homography
    followed by a cubic correction (the lens's distortion over one board).  Localisation noise
    and gross corner errors show; perspective and distortion do not."""
    src = np.asarray(obj, np.float64)[:, :2]
    dst = np.asarray(img, np.float64).reshape(-1, 2)
    H, _ = cv2.findHomography(src, dst, 0)
    if H is None:
        return float("inf")
    mapped = cv2.perspectiveTransform(src.reshape(-1, 1, 2), H).reshape(-1, 2)
    u = (mapped - mapped.mean(axis=0)) / max(float(mapped.std()), 1e-9)
    x, y = u[:, 0], u[:, 1]
    basis = np.stack([np.ones_like(x), x, y, x * x, x * y, y * y, x ** 3, x * x * y, x * y * y, y ** 3], axis=1)
    res = dst - mapped
    coef, *_ = np.linalg.lstsq(basis, res, rcond=None)
    return float(np.sqrt(np.mean(np.sum((res - basis @ coef) ** 2, axis=1))))


def find_chessboard(gray: np.ndarray, size: tuple[int, int], obj: np.ndarray) -> tuple[np.ndarray | None, str]:
    """Inner corners (N, 2) px of a chessboard of ``size`` (cols, rows), and which detector gave them.

    Both OpenCV detectors run: ``findChessboardCornersSB`` (accuracy; exhaustive as fallback) and
    the classic ``findChessboardCorners`` + ``cornerSubPix``, which finds blurred, low-contrast
    boards the sector-based one misses.  When both succeed the one closer to a smooth board map
    (:func:`grid_fit_rms`) is taken.  (None, "") when neither finds the board.
    """
    found: dict[str, np.ndarray] = {}
    ok, c = cv2.findChessboardCornersSB(gray, size, flags=cv2.CALIB_CB_ACCURACY)
    if not ok:
        ok, c = cv2.findChessboardCornersSB(gray, size, flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
    if ok:
        found["sb"] = c.reshape(-1, 2).astype(np.float64)
    ok, c = cv2.findChessboardCorners(gray, size, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if ok:
        pts = c.reshape(-1, 2)
        square = float(np.median(np.linalg.norm(np.diff(pts.reshape(size[1], size[0], 2), axis=1), axis=2)))
        win = int(np.clip(square * 0.4, 2, 11))
        crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-4)
        c = cv2.cornerSubPix(gray, c.astype(np.float32), (win, win), (-1, -1), crit)
        found["classic"] = c.reshape(-1, 2).astype(np.float64)
    if not found:
        return None, ""
    best = min(found, key=lambda k: grid_fit_rms(found[k], obj))
    return found[best], best


def save_board(spec: BoardSpec, path: str | os.PathLike[str]) -> None:
    """Write ``board.json`` atomically."""
    atomic_write_text(path, json.dumps(spec.to_json(), indent=1) + "\n")


def load_board(path: str | os.PathLike[str]) -> BoardSpec:
    """Read ``board.json``; CaptureError naming the file if it is malformed."""
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
        return BoardSpec(pattern=str(doc["pattern"]), rows=int(doc["rows"]), cols=int(doc["cols"]),
                         square_mm=float(doc["square_mm"]), marker_mm=float(doc.get("marker_mm", 0.0)),
                         dictionary=str(doc.get("dictionary", "DICT_5X5_100")))
    except FileNotFoundError as err:
        raise CaptureError(f"{path}: board description not found") from err
    except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
        raise CaptureError(f"{path}: not a valid board description ({err})") from err
