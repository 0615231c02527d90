"""Frames from an OpenCV video device (``/dev/video0``, ``0``) or a video file."""

from __future__ import annotations

import logging
from collections.abc import Iterator

import cv2

from cellctl.errors import CaptureError, DeviceError
from drivers.camera.frame import Frame

log = logging.getLogger(__name__)


def video_frames(device: str | int, count: int = 1, grayscale: bool = False) -> Iterator[Frame]:
    """Up to ``count`` frames from ``device``; a dropped frame is skipped with a warning."""
    dev = int(device) if isinstance(device, str) and device.isdigit() else device
    cap = cv2.VideoCapture(dev)
    if not cap.isOpened():
        raise DeviceError(f"{device}: cannot open video device")
    label = str(device).rsplit("/", 1)[-1]
    try:
        misses = 0
        for i in range(count):
            ok, image = cap.read()
            if not ok or image is None:
                misses += 1
                log.warning("skipping frame %s_%03d: the device returned no image", label, i)
                if misses > 3:
                    raise CaptureError(f"{device}: device stopped delivering frames after {i} reads")
                continue
            if grayscale and image.ndim == 3:
                image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
            yield Frame(f"{label}_{i:03d}", image)
    finally:
        cap.release()
