"""Pilot flows over the real cell job (cellctl.cell) and the GRBL simulator: stages run from the Job
screen, a stage cancelled leaves the job byte for byte as before, a parameter refused by the job never
reaches job.toml, a frame excluded makes calibrate stale. Expected values are read from the job's own
files (camera.json, job.toml, the manifest), not from the UI."""

from __future__ import annotations

import hashlib
import json
from importlib import resources
from pathlib import Path

import pytest

from cellctl.profile import load_profile
from simulators.grbl.testing import running_simulator
from tests.tui.tuikit import FAST, machine_app, until

TABLE = Path(str(resources.files("cellctl.profiles").joinpath("knife-table.toml")))
SIM = {"resolution": [1024, 683], "calib_views": 5, "seed": 3}


def _tree(root: Path) -> dict[str, str]:
    """sha256 of every file under the job folder but the lock and the stage logs (what 'as before' means)."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*"))
            if p.is_file() and not p.name.endswith(".lock") and p.relative_to(root).parts[0] != "logs"}


@pytest.mark.slow
async def test_stages_run_cancel_and_refuse_on_the_real_job(tmp_path: Path) -> None:
    from cellctl.cell import create_job

    job = create_job(tmp_path / "job", sim="saddle", grab=5, sim_options=SIM, machine=TABLE)
    with running_simulator(time_scale=20.0, settings=FAST) as sim:
        app, ctl = machine_app(sim.path, job=job)
        app.profile = load_profile(TABLE)
        async with app.run_test(size=(120, 40)) as pilot:
            await until(pilot, lambda: app.connected)
            await pilot.press("n")                                   # import
            await until(pilot, lambda: app.stage_run is None and "done" in app.message, 60, "import")
            await pilot.press("n")                                   # calibrate
            await until(pilot, lambda: app.stage_run is None and "calibrate fresh" in app.message, 120, "calibrate")
            cam = json.loads((tmp_path / "job" / "calibrate" / "camera.json").read_text())
            await pilot.press("2")
            await pilot.pause(0.3)
            cal = str(app.screen.query_one("#calibration").render())
            assert f"{cam['rms_px']:.4g}" in cal                      # the calibration as camera.json has it
            # cancel reconstruct while it runs: the folder is as before, byte for byte
            await pilot.press("1")
            before = _tree(tmp_path / "job")
            await pilot.press("n")
            await until(pilot, lambda: [s.state for s in job.status()][2] == "running", 60, "reconstruct running")
            stages = app.screen.query_one("#stages")
            await until(pilot, lambda: "running" in str(stages.get_row("reconstruct")[1]), 10, "shown running")
            await pilot.press("c")
            await until(pilot, lambda: app.stage_run is None, 60, "cancelled")
            assert "cancelled" in app.message
            assert _tree(tmp_path / "job") == before
            assert [s.state for s in job.status()][:3] == ["fresh", "fresh", "never"]
            # a value the job refuses (ParamError) stays at the field; job.toml is untouched
            toml_before = (tmp_path / "job" / "job.toml").read_bytes()
            await pilot.press("down", "down", "down", "down", "p")    # flatten's parameters
            await pilot.pause(0.2)
            name = next(s.name for s in job.param_specs("flatten") if s.kind in ("int", "float"))
            field = app.screen.query_one(f"#param-{name}")
            field.value = ""
            field.focus()
            await pilot.press(*"-5e9", "enter")
            await pilot.pause(0.2)
            assert "refused" in str(app.screen.query_one(f"#reason-{name}").render())
            await pilot.press("escape")
            assert (tmp_path / "job" / "job.toml").read_bytes() == toml_before
            # exclude a frame on the Capture screen: calibrate goes stale (the manifest says so)
            await pilot.press("2", "t")
            await pilot.pause(0.2)
            assert job.frames()[0].excluded and [s.state for s in job.status()][1] == "stale"
            await pilot.press("q")
