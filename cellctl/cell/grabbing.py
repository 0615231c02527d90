"""Frames from a live camera into a job: at ``create_job`` and, later, ``CellJob.add_frames``.

Each frame is PNG-encoded and written atomically into JOB/frames/ as ``grab_NNN.png``, numbered on
after the grabs the job already has; frames.json is then rewritten (sha256, size, EXIF) as the
import does it. A frame that cannot be read ends the grab with one line; the frames grabbed before
it are kept and indexed.
"""

from __future__ import annotations

import json
import re
import threading
import time
from collections.abc import Callable
from pathlib import Path

from cellctl.cell import jobfile as J
from cellctl.cell.types import ProgressEvent, RunCancelled
from cellctl.errors import CaptureError, CellError, ConfigError
from cellctl.fsio import atomic_write_bytes, atomic_write_text

GRAB = re.compile(r"grab_(\d+)\.png$")


def next_grab_number(folder: Path) -> int:
    """One more than the highest ``grab_NNN.png`` in ``folder`` (0 when there is none)."""
    nums = [int(m.group(1)) for p in folder.glob("grab_*.png") if (m := GRAB.match(p.name))] if folder.is_dir() else []
    return max(nums, default=-1) + 1


def interval_trigger(interval_s: float, cancel: threading.Event) -> Callable[[int], bool]:
    """A ``wait_key`` for grab_frames that fires every ``interval_s`` s and stops at once on ``cancel``."""
    t0: list[float] = []

    def wait(k: int) -> bool:
        if not t0:
            t0.append(time.monotonic())
        return not cancel.wait(max(0.0, t0[0] + k * interval_s - time.monotonic()))

    return wait


def write_grabs(source: str, out: Path, count: int, *, interval_s: float | None = None,
                wait_key: Callable[[int], bool] | None = None, first: int = 0,
                on_frame: Callable[[int, str], None] | None = None) -> list[str]:
    """Grab up to ``count`` frames from ``source`` into ``out`` as ``grab_{first + k:03d}.png``.

    Returns the names written. A CellError during the grab (the camera stops, a video ends) is
    raised with the count of frames already written; those stay on disk.
    """
    import cv2

    from drivers.camera.grab import grab_frames

    if count < 1:
        raise ConfigError(f"grab {count}: give at least 1 frame")
    if interval_s is None and wait_key is None:
        raise ConfigError("a live camera grabs on a key or at an interval: give --interval SECONDS")
    if interval_s is not None and interval_s < 0:
        raise ConfigError(f"interval {interval_s:g} s: give 0 or more seconds")
    out.mkdir(parents=True, exist_ok=True)
    names: list[str] = []
    try:
        for frame in grab_frames(source, count, interval_s if wait_key is None else None, wait_key):
            ok, buf = cv2.imencode(".png", frame.image)
            if not ok:
                raise CaptureError(f"{source}: frame {frame.name} could not be encoded")
            name = f"grab_{first + len(names):03d}.png"
            atomic_write_bytes(out / name, buf.tobytes())
            names.append(name)
            if on_frame is not None:
                on_frame(len(names), name)
    except CellError as err:
        if not names:
            raise
        raise type(err)(f"{err}; the {len(names)} frames grabbed before are kept") from err
    return names


def add_frames(root: Path, source: str, count: int, interval_s: float = 0.0,
               progress: Callable[[ProgressEvent], None] | None = None,
               cancel: threading.Event | None = None) -> list[str]:
    """Grab ``count`` more frames into the job at ``root`` (the caller holds the job's run lock)."""
    cancel = cancel or threading.Event()
    emit = progress or (lambda ev: None)
    folder = root / J.FRAMES
    names: list[str] = []

    def on_frame(n: int, name: str) -> None:
        names.append(name)
        emit(ProgressEvent("grab", n / count, f"{name} ({n}/{count})", {"frame": name}))

    try:
        write_grabs(source, folder, count, wait_key=interval_trigger(interval_s, cancel),
                    first=next_grab_number(folder), on_frame=on_frame)
    finally:
        if names:   # whatever was grabbed goes into the index, even when the grab then failed
            atomic_write_text(root / J.FRAMES_JSON, json.dumps(J.index_frames(root), indent=1) + "\n")
    if cancel.is_set() and len(names) < count:
        raise RunCancelled(f"grab from {source}: cancelled after {len(names)} of {count} frames (kept)")
    return names

