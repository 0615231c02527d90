"""Live-camera import: N frames grabbed through OpenCV VideoCapture on an interval or a key; a
video file made with cv2.VideoWriter stands in for the camera (VideoCapture opens it the same way)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest

from cellctl.cell import create_job

from .conftest import CELLCTL, cellctl

FPS, N = 10.0, 40


@pytest.fixture
def video(tmp_path: Path) -> Path:
    """40 frames at 10 fps; frame i is uniformly grey level 40 + 5 i (so a grab names its frame)."""
    path = tmp_path / "camera.avi"
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (320, 240))
    assert out.isOpened()
    for i in range(N):
        out.write(np.full((240, 320, 3), 40 + 5 * i, np.uint8))
    out.release()
    return path


def frame_index(path: Path) -> int:
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    assert img is not None and img.shape == (240, 320)
    return int(round((float(img.mean()) - 40) / 5))


def test_grab_on_an_interval(video: Path, tmp_path: Path) -> None:
    cellctl("job", "new", tmp_path / "job", "--camera", video, "--grab", 4, "--interval", 0.5)
    frames = sorted((tmp_path / "job" / "frames").glob("grab_*.png"))
    assert [f.name for f in frames] == [f"grab_{k:03d}.png" for k in range(4)]
    idx = [frame_index(f) for f in frames]
    assert idx[0] <= 2 and all(b > a for a, b in zip(idx, idx[1:]))       # later frames of the "live" stream
    assert idx[-1] >= 3 * 0.5 * FPS - 1                                    # 0.5 s apart at 10 fps: >= 5 frames
    import json

    index = json.loads((tmp_path / "job" / "frames.json").read_text())["views"]
    assert sorted(index) == [f.name for f in frames]


def test_grab_on_a_key_and_stop_early(video: Path, tmp_path: Path) -> None:
    job = create_job(tmp_path / "api", camera=str(video), grab=5, wait_key=lambda k: k < 3)
    assert [f.name for f in job.frames()] == ["grab_000.png", "grab_001.png", "grab_002.png"]
    proc = subprocess.run([*CELLCTL, "job", "new", str(tmp_path / "cli"), "--camera", str(video), "--grab", "5"],
                          input="\n\nq\n", capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert len(list((tmp_path / "cli" / "frames").glob("grab_*.png"))) == 2
    assert proc.stderr.count("Enter to grab") == 3


def test_a_camera_that_does_not_open(tmp_path: Path) -> None:
    proc = cellctl("job", "new", tmp_path / "job", "--camera", tmp_path / "none.avi", "--grab", 2,
                   "--interval", 0.1, check=False)
    assert proc.returncode != 0 and "cannot open the camera" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "job").exists()                               # nothing left behind
