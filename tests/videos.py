"""A stand-in for a live camera in tests: a video file, which OpenCV's VideoCapture opens the same way."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def grey_ramp_video(path: Path, frames: int, fps: float, size: tuple[int, int] = (320, 240)) -> Path:
    """An MJPG video of ``frames`` uniform frames, frame i at grey level 40 + 5 i (so a grab names its frame)."""
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    assert out.isOpened()
    for i in range(frames):
        out.write(np.full((size[1], size[0], 3), 40 + 5 * i, np.uint8))
    out.release()
    return path
