"""Opening a frame source by URL: a folder path, a video device path or a device index."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

from cellctl.errors import CaptureError
from drivers.camera.folder import folder_frames
from drivers.camera.frame import Frame
from drivers.camera.video import video_frames


def open_source(url_or_folder: str | os.PathLike[str] | int, grayscale: bool = False, count: int = 1) -> Iterator[Frame]:
    """Frames from a folder, ``/dev/videoN``, ``video:N`` or an integer index (``count`` frames from a device)."""
    if isinstance(url_or_folder, int):
        return video_frames(url_or_folder, count, grayscale)
    text = os.fspath(url_or_folder)
    if text.startswith("video:"):
        return video_frames(text[len("video:"):], count, grayscale)
    if text.isdigit() or text.startswith("/dev/video"):
        return video_frames(text, count, grayscale)
    return folder_frames(Path(text), grayscale)


def load_frames(url_or_folder: str | os.PathLike[str] | int, min_frames: int = 1, grayscale: bool = False,
                count: int = 1) -> list[Frame]:
    """All usable frames of a source; CaptureError naming the source when fewer than ``min_frames``."""
    frames = list(open_source(url_or_folder, grayscale, count))
    if len(frames) < min_frames:
        got = ", ".join(f.name for f in frames) or "none"
        raise CaptureError(f"{url_or_folder}: too few usable frames: {len(frames)} (need {min_frames}; usable: {got})")
    return frames
