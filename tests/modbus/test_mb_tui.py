"""The terminal UI drives a Modbus cutter through the same machine surface as a GRBL controller: the
backend from ``open_backend``, the pre-flight from ``machine_info``, a jog key, start, hold and resume.
Headless (Textual's Pilot) against the Modbus cutter simulator on loopback TCP; ground truth: the
cutter's executed-block log against the G-code interpreter. Lengths mm."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from cellctl.machine import MachineController
from cellctl.machine.factory import open_backend
from cellctl.profile import load_profile
from cellctl.tui import CellApp

TABLE = Path(__file__).resolve().parents[2] / "cellctl" / "profiles" / "modbus_table.toml"


async def _until(pilot, predicate, timeout: float = 20.0) -> None:  # type: ignore[no-untyped-def]
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while not predicate():
        assert loop.time() < end, "condition not reached"
        await pilot.pause(0.05)


async def test_tui_jogs_holds_and_runs_a_modbus_job(modbus_sim, mbkit, tmp_path: Path) -> None:
    profile = load_profile(TABLE)
    sim = modbus_sim("tcp", time_scale=5.0, machine=profile)
    prog = tmp_path / "square.nc"
    text = "G21 G90 G54\nG0 Z5\nG0 X10 Y10\nG1 Z-1 F600\nG1 X200 F3000\nG1 Y200\nG1 X10\nG1 Y10\nG0 Z5\n"
    prog.write_text(text)
    machine = open_backend(profile, url=sim.url)
    ctl = MachineController(machine)
    app = CellApp(ctl, program=prog, profile=profile, kind="Modbus")
    async with app.run_test() as pilot:
        await _until(pilot, lambda: app.connected and ctl.snapshot().state == "Idle")
        await pilot.press("left")                      # one jog step, X -1 mm, as a one-block job
        await _until(pilot, lambda: sim.cutter.counters.accepted == 1 and ctl.snapshot().state == "Idle")
        assert ctl.snapshot().mpos == pytest.approx((-1.0, 0.0, 0.0), abs=1e-3)
        await pilot.press("d")                         # the dry run a real cut needs (on its own simulator)
        await _until(pilot, lambda: "dry run of square.nc: passed" in app.message, 60)
        assert sim.cutter.counters.accepted == 1       # the dry run moved nothing here
        await pilot.press("s", "y")                    # the real cut asks first
        await _until(pilot, lambda: ctl.snapshot().state == "Run" and len(sim.executed) >= 5)
        await pilot.press("space")
        await _until(pilot, lambda: ctl.snapshot().state == "Hold:0")
        held = len(sim.executed)
        await pilot.pause(0.5)
        assert len(sim.executed) <= held + 1           # nothing more completes while held
        await pilot.press("r")
        await _until(pilot, lambda: ctl.snapshot().job == "finished", 60)
        await pilot.pause(0.3)
        assert "acked 9/9" in str(app.screen.query_one("#job-lines").render())
        await pilot.press("q")
    # the job started where the jog left the tool; every block once, in order
    mbkit.assert_log_matches(sim.executed[1:], mbkit.truth(text, (-1.0, 0.0, 0.0), profile.work_origin))
