"""The per-command chain (each stage its own ``cellctl`` command, as ``python -m cellctl.demo
--chain`` runs it) on the template job's synthetic capture, cut on the GRBL simulator: the
executed-block log must equal the program's motion blocks."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cellctl.demo_steps import TABLE, compare, grbl_simulator

from .conftest import cellctl


@pytest.mark.slow
def test_per_command_chain_frames_to_cut(template: Path, tmp_path: Path) -> None:
    frames, out = template / "frames", tmp_path
    cellctl("calibrate", frames / "calibration", "-o", out / "camera.json")
    cellctl("reconstruct", frames, "--camera", out / "camera.json", "-o", out / "model")
    cellctl("model", out / "model", "-o", out / "mesh.ply")
    cellctl("flatten", out / "model", "-o", out / "pattern.dxf", "--report", out / "flatten.json")
    cellctl("cam", out / "pattern.dxf", "-o", out / "pattern.nc", "--machine", TABLE, "--layers", "CUT",
            "--place", "lower-left", "--report", out / "cam.json")
    rec = json.loads((out / "model" / "report.json").read_text())
    assert rec["truth"]["error_mm"]["max_3d"] < 0.5
    with grbl_simulator(out) as (tty, log, origin):
        cellctl("stream", out / "pattern.nc", "--port", tty, "--machine", TABLE, "--quiet",
                "--journal", out / "journal", "--report", out / "stream.json")
    compare(log, out / "pattern.nc", origin, start=origin)   # SystemExit when they differ
    assert json.loads((out / "stream.json").read_text())["job_state"] == "finished"
