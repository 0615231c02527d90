"""Live-camera import: N frames grabbed through OpenCV VideoCapture on an interval or a key; a
video file made with cv2.VideoWriter stands in for the camera (VideoCapture opens it the same way)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import cv2
import pytest

from cellctl.cell import create_job
from cellctl.errors import CellError

from .conftest import CELLCTL, cellctl
from tests.videos import grey_ramp_video

FPS, N = 10.0, 40


@pytest.fixture
def video(tmp_path: Path) -> Path:
    """N frames at FPS; frame i is uniformly grey level 40 + 5 i (so a grab names its frame)."""
    return grey_ramp_video(tmp_path / "camera.avi", N, FPS)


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


def test_add_frames_to_a_job_makes_import_and_after_stale(video: Path, tmp_path: Path) -> None:
    import json

    from cellctl.cell import RunCancelled

    job = create_job(tmp_path / "job", camera=str(video), grab=3, interval_s=0.1)
    job.run(until="import")
    assert job.status()[0].state == "fresh"
    events = []
    added = job.add_frames(str(video), 3, 0.2, progress=events.append)
    assert added == ["grab_003.png", "grab_004.png", "grab_005.png"]          # numbered on after the job's
    index = json.loads((tmp_path / "job" / "frames.json").read_text())["views"]
    assert sorted(index) == [f"grab_{k:03d}.png" for k in range(6)]
    import hashlib

    for name in added:                                                      # checksummed as the import does it
        assert index[name]["sha256"] == hashlib.sha256((tmp_path / "job" / "frames" / name).read_bytes()).hexdigest()
    idx = [frame_index(tmp_path / "job" / "frames" / n) for n in added]
    assert all(b > a for a, b in zip(idx, idx[1:]))                          # later frames of the stream
    assert [e.fraction for e in events] == [1 / 3, 2 / 3, 1.0]
    assert [s.state for s in job.status()][:2] == ["stale", "never"]
    job.run(until="import")
    assert json.loads((tmp_path / "job" / "import" / "frames.json").read_text())["frames"].keys() == index.keys()
    # the video ends (40 frames at 10 fps = 4 s) after some grabs at 1.5 s: one line, the grabbed ones kept
    with pytest.raises(CellError) as err:
        job.add_frames(str(video), 5, 1.5)
    kept = sorted(json.loads((tmp_path / "job" / "frames.json").read_text())["views"])
    assert len(str(err.value).splitlines()) == 1 and "video ended" in str(err.value)
    assert f"the {len(kept) - 6} frames grabbed before are kept" in str(err.value) and len(kept) == 9
    assert sorted(p.name for p in (tmp_path / "job" / "frames").glob("*.png")) == kept
    # a cancel between frames keeps what was grabbed
    import threading

    cancel = threading.Event()
    with pytest.raises(RunCancelled):
        job.add_frames(str(video), 5, 0.3, progress=lambda ev: cancel.set(), cancel=cancel)
    assert len(json.loads((tmp_path / "job" / "frames.json").read_text())["views"]) == 10
