"""Grabbing N frames from a live camera (OpenCV VideoCapture: an index, a device path or a URL)
on a key press or at an interval. A video file opens the same way and plays in real time: each
grab takes the frame at the elapsed time, as a live camera would show it."""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable, Iterator

import cv2
import numpy as np

from cellctl.errors import CaptureError, DeviceError
from drivers.camera.frame import Frame

log = logging.getLogger(__name__)


class _Latest:
    """Reads a live device continuously in a thread, keeping the newest frame (no stale buffer)."""

    def __init__(self, cap: cv2.VideoCapture) -> None:
        self.cap, self.frame, self.error = cap, None, None
        self.cond = threading.Condition()
        self.seq = 0
        self.stop = False
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self) -> None:
        misses = 0
        while not self.stop:
            ok, img = self.cap.read()
            with self.cond:
                if ok and img is not None:
                    self.frame, self.seq, misses = img, self.seq + 1, 0
                else:
                    misses += 1
                    if misses > 50:
                        self.error = "the device stopped delivering frames"
                        self.cond.notify_all()
                        return
                    time.sleep(0.01)
                self.cond.notify_all()

    def take(self, after: int, timeout: float = 5.0) -> tuple[np.ndarray, int]:
        with self.cond:
            if not self.cond.wait_for(lambda: self.seq > after or self.error, timeout):
                raise DeviceError(f"no frame from the camera within {timeout:g} s")
            if self.error and self.seq <= after:
                raise CaptureError(self.error)
            return self.frame, self.seq  # type: ignore[return-value]


def grab_frames(source: str | int, count: int, interval_s: float | None = None,
                wait_key: Callable[[int], bool] | None = None) -> Iterator[Frame]:
    """``count`` frames named ``grab_000`` ...; each on ``wait_key(k)`` returning True (False stops
    early), or every ``interval_s`` seconds. One of the two triggers must be given."""
    if (interval_s is None) == (wait_key is None):
        raise ValueError("give exactly one of interval_s and wait_key")
    dev: str | int = int(source) if isinstance(source, str) and source.isdigit() else source
    cap = cv2.VideoCapture(dev)
    if not cap.isOpened():
        raise DeviceError(f"{source}: cannot open the camera (index, device path or URL)")
    is_file = isinstance(dev, str) and os.path.isfile(dev)
    fps = cap.get(cv2.CAP_PROP_FPS) or 0.0
    n_file = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    live = None if is_file else _Latest(cap)
    try:
        t0, seq, last_idx = time.monotonic(), 0, -1
        for k in range(count):
            if wait_key is not None:
                if not wait_key(k):
                    return
            else:
                delay = t0 + k * interval_s - time.monotonic()  # type: ignore[operator]
                if delay > 0:
                    time.sleep(delay)
            if live is not None:
                img, seq = live.take(seq)
            else:
                idx = max(last_idx + 1, int(round((time.monotonic() - t0) * fps))) if fps > 0 else last_idx + 1
                if n_file and idx >= n_file:
                    raise CaptureError(f"{source}: the video ended after {k} grabs ({n_file} frames at {fps:g} fps)")
                cap.set(cv2.CAP_PROP_POS_FRAMES, idx)
                ok, img = cap.read()
                if not ok or img is None:
                    raise CaptureError(f"{source}: no frame at {idx} (the video ended after {k} grabs)")
                last_idx = idx
            yield Frame(f"grab_{k:03d}", img.copy())
    finally:
        if live is not None:
            live.stop = True
            live.thread.join(2)
        cap.release()
