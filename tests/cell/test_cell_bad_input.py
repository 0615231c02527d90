"""Bad input: one line naming the stage and the cause, the stage marked failed in the manifest,
nothing earlier lost (the artefacts of the stages before it byte-identical)."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from cellctl.cell import open_job

from .conftest import TABLE, cellctl, hashes, states

pytestmark = pytest.mark.slow   # each runs stages of a copied job (a few seconds to ~20 s under load)


def refused(job: Path, *args: object) -> str:
    proc = cellctl("run", job, "--quiet", *args, check=False)
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


def earlier_intact(job: Path, before: dict[str, str], stage: str) -> None:
    stages = ("import", "calibrate", "reconstruct", "model", "flatten", "cam", "cut")
    keep = stages[:stages.index(stage)]
    after = hashes(job)
    for rel, digest in before.items():
        if rel.split("/")[0] in keep:
            assert after[rel] == digest and (job / rel).is_file(), rel
    st = states(job)
    assert all(st[s] == "fresh" for s in keep)
    assert st[stage] == "failed"
    man = json.loads((job / "manifest.json").read_text())
    assert man["stages"][stage]["error"].startswith(f"{stage}: ")
    assert "running" not in man


def test_empty_frames_folder(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    cellctl("job", "new", tmp_path / "job", "--frames", tmp_path / "empty")
    line = refused(tmp_path / "job")
    assert line.startswith("cellctl run: error: import: ") and "no image frames" in line
    assert states(tmp_path / "job")["import"] == "failed"


def test_unreadable_image_then_excluded(template: Path, tmp_path: Path) -> None:
    src = tmp_path / "frames"
    shutil.copytree(template / "frames", src)
    (src / "view_002.png").write_bytes(b"\x89PNG\r\n\x1a\n" + os.urandom(300))
    cellctl("job", "new", tmp_path / "job", "--frames", src, "--machine", TABLE)
    line = refused(tmp_path / "job", "--until", "import")
    assert "import: frames/view_002.png: unreadable or corrupt image" in line
    cellctl("job", "exclude", tmp_path / "job", "view_002.png")
    cellctl("run", tmp_path / "job", "--until", "import")
    assert json.loads((tmp_path / "job" / "import" / "frames.json").read_text())["excluded"] == ["view_002.png"]


def test_camera_json_for_another_resolution(template: Path, tmp_path: Path) -> None:
    cal = json.loads((template / "calibrate" / "camera.json").read_text())
    cal["image_size"] = [1920, 1080]
    (tmp_path / "other.json").write_text(json.dumps(cal))
    job = tmp_path / "job"
    cellctl("job", "new", job, "--frames", template / "frames", "--camera-cal", tmp_path / "other.json")
    assert json.loads((job / "camera.json").read_text())["image_size"] == [1920, 1080]
    line = refused(job, "--until", "calibrate")
    assert "calibrate: " in line and "1920x1080 px" in line and "1024x683 px" in line
    earlier_intact(job, hashes(job), "calibrate")
    # the right calibration, supplied: used as it is, no board frames needed
    good = tmp_path / "good"
    cellctl("job", "new", good, "--frames", template / "frames", "--camera-cal", template / "calibrate" / "camera.json")
    cellctl("run", good, "--until", "calibrate", "--quiet")
    assert open_job(good).status()[1].figures["source"] == "supplied"
    assert (good / "calibrate" / "camera.json").read_bytes() == (template / "calibrate" / "camera.json").read_bytes()


def test_too_few_reconstructed_points(job: Path) -> None:
    before = hashes(job)
    open_job(job).set_param("reconstruct", "min_points", "500")
    line = refused(job)
    assert "reconstruct: only" in line and "points reconstructed" in line and "min_points" in line
    earlier_intact(job, before, "reconstruct")


def test_pattern_larger_than_the_sheet(job: Path) -> None:
    before = hashes(job)
    j = open_job(job)
    j.set_param("cam", "sheet_width", "200")
    line = refused(job)
    assert "cam: the pattern" in line and "does not fit the sheet 200.0 x 800.0 mm" in line
    earlier_intact(job, before, "cam")
    j.set_param("cam", "sheet_width", "1000")
    j.set_param("cam", "sheet_origin_x", "400")   # 400 + 1000 mm runs off the 1300 mm table
    line = refused(job)
    assert "cam: the sheet 1000.0 x 800.0 mm at (400, 0) reaches beyond the machine's travel" in line


def test_machine_that_does_not_answer(job: Path) -> None:
    master, slave = os.openpty()   # a port with nothing behind it: nobody answers
    try:
        j = open_job(job)
        j.set_param("cut", "port", os.ttyname(slave))
        j.set_param("cut", "status_timeout", "1")
        before = hashes(job)
        line = refused(job)
        assert line.startswith("cellctl run: error: cut: ") and os.ttyname(slave) in line
        earlier_intact(job, before, "cut")
    finally:
        os.close(master)
        os.close(slave)
