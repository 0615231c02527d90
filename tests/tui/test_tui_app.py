"""The terminal UI, headless (Textual's Pilot), against the GRBL simulator over a real pty."""

from __future__ import annotations

import asyncio
from pathlib import Path

from cellctl.commands.tui import job_from_file
from cellctl.machine import MachineController
from cellctl.machine.grbl import GrblMachine
from cellctl.tui import CellApp
from simulators.grbl.testing import running_simulator

FAST = {110: 6000.0, 111: 6000.0, 112: 6000.0, 120: 1000.0, 121: 1000.0, 122: 1000.0}


async def _until(pilot, predicate, timeout: float = 20.0) -> None:  # type: ignore[no-untyped-def]
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while not predicate():
        assert loop.time() < end, "condition not reached"
        await pilot.pause(0.05)


async def test_tui_jogs_and_runs_a_program(tmp_path: Path) -> None:
    prog = tmp_path / "square.nc"
    prog.write_text("G21 G90\nG1 X5 Y0 F3000\nG1 X5 Y5\nG1 X0 Y5\nG1 X0 Y0\n")
    with running_simulator(time_scale=20.0, settings=FAST) as sim:
        ctl = MachineController(GrblMachine(sim.path))
        app = CellApp(ctl, program=prog, make_job=job_from_file)
        async with app.run_test() as pilot:
            await _until(pilot, lambda: app.connected and ctl.snapshot().state == "Idle")
            await pilot.press("right")  # one jog step: X +1 mm
            await _until(pilot, lambda: (ctl.snapshot().mpos or (0,))[0] > 0.999 and ctl.snapshot().state == "Idle")
            assert abs(ctl.snapshot().mpos[0] - 1.0) < 1e-3  # type: ignore[index]
            await pilot.press("s")
            await _until(pilot, lambda: ctl.snapshot().job == "finished")
            await pilot.pause(0.3)  # let the 5 Hz refresh render the final state
            text = str(app.query_one("#job-lines").render())
            assert "acked 5/5" in text
            await pilot.press("q")
    ends = [tuple(round(c, 3) for c in r["end"]) for r in sim.executed if r["mode"] == "G1"]
    # the jog moved machine X by +1 before the job; the program's square is in work = machine coordinates
    assert ends[-4:] == [(5.0, 0.0, 0.0), (5.0, 5.0, 0.0), (0.0, 5.0, 0.0), (0.0, 0.0, 0.0)]


async def test_tui_feed_hold_reaches_the_controller(tmp_path: Path) -> None:
    prog = tmp_path / "long.nc"
    prog.write_text("G21 G90\nG1 X150 F600\n")
    with running_simulator(time_scale=5.0, settings=FAST) as sim:
        ctl = MachineController(GrblMachine(sim.path))
        app = CellApp(ctl, program=prog, make_job=job_from_file)
        async with app.run_test() as pilot:
            await _until(pilot, lambda: app.connected and ctl.snapshot().state == "Idle")
            await pilot.press("s")
            await _until(pilot, lambda: ctl.snapshot().state == "Run")
            await pilot.press("space")
            await _until(pilot, lambda: ctl.snapshot().state == "Hold:0")
            x_held = ctl.snapshot().mpos[0]  # type: ignore[index]
            await pilot.pause(0.5)
            assert ctl.snapshot().mpos[0] == x_held and x_held < 150.0  # type: ignore[index]
            await pilot.press("x")
            await _until(pilot, lambda: ctl.snapshot().job == "stopped")
            await pilot.press("q")
