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
            ok, corners = cv2.findChessboardCornersSB(gray, size, flags=cv2.CALIB_CB_ACCURACY)
            if not ok:
                ok, corners = cv2.findChessboardCornersSB(gray, size, flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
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
