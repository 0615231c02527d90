"""``cellctl job grab JOB --camera SOURCE``: more frames from a live camera (a video file plays as one)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from tests.videos import grey_ramp_video


def cellctl(*args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cellctl.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=120)


def test_grab_adds_frames_and_makes_import_stale(tmp_path: Path) -> None:
    video = grey_ramp_video(tmp_path / "cam.avi", 40, 10.0)
    job = tmp_path / "job"
    assert cellctl("job", "new", job, "--camera", video, "--grab", 3, "--interval", 0.1).returncode == 0
    assert cellctl("run", job, "--until", "import").returncode == 0
    before = {p.name: p.read_bytes() for p in (job / "frames").iterdir()}
    proc = cellctl("job", "grab", job, "--camera", video, "--count", 3, "--interval", 0.1)
    assert proc.returncode == 0, proc.stderr
    assert "grab_003.png, grab_004.png, grab_005.png" in proc.stdout
    views = json.loads((job / "frames.json").read_text())["views"]
    assert sorted(views) == [f"grab_{k:03d}.png" for k in range(6)]
    assert all((job / "frames" / n).read_bytes() == b for n, b in before.items())   # earlier frames untouched
    import_row = cellctl("job", "status", job).stdout.splitlines()[1].split()
    assert import_row[:2] == ["import", "stale"]                                         # import must rerun
    # a camera that does not open: one line, nothing added
    bad = cellctl("job", "grab", job, "--camera", tmp_path / "none.avi", "--count", 2)
    assert bad.returncode != 0 and len(bad.stderr.strip().splitlines()) == 1 and "camera" in bad.stderr
    assert sorted(json.loads((job / "frames.json").read_text())["views"]) == sorted(views)
