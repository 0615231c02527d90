"""The terminal UI, headless (Textual's Pilot), against the GRBL simulator over a real pty."""

from __future__ import annotations

import asyncio
from pathlib import Path

from cellctl.commands.tui import job_maker
from cellctl.machine import MachineController
from cellctl.machine.grbl import GrblMachine
from cellctl.profile import load_profile
from cellctl.tui import CellApp
from simulators.grbl.testing import running_simulator

FAST = {110: 6000.0, 111: 6000.0, 112: 6000.0, 120: 1000.0, 121: 1000.0, 122: 1000.0}


async def _until(pilot, predicate, timeout: float = 20.0) -> None:  # type: ignore[no-untyped-def]
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while not predicate():
        assert loop.time() < end, "condition not reached"
        await pilot.pause(0.05)


def _app(port: str, prog: Path) -> tuple[CellApp, MachineController]:
    machine = GrblMachine(port)
    ctl = MachineController(machine)
    return CellApp(ctl, program=prog, make_job=job_maker(ctl, machine, load_profile(), False)), ctl


async def test_tui_jogs_and_runs_a_program(tmp_path: Path) -> None:
    prog = tmp_path / "square.nc"
    prog.write_text("G21 G90 G10 L20 P1 X0 Y0\nG1 X-5 Y0 F3000\nG1 X-5 Y-5\nG1 X0 Y-5\nG1 X0 Y0\n")
    with running_simulator(time_scale=20.0, settings=FAST) as sim:
        app, ctl = _app(sim.path, prog)
        async with app.run_test() as pilot:
            await _until(pilot, lambda: app.connected and ctl.snapshot().state == "Idle")
            await pilot.press("left")  # one jog step: X -1 mm (Grbl's machine space is negative)
            await _until(pilot, lambda: (ctl.snapshot().mpos or (0,))[0] < -0.999 and ctl.snapshot().state == "Idle")
            assert abs(ctl.snapshot().mpos[0] + 1.0) < 1e-3  # type: ignore[index]
            await pilot.press("s")
            await _until(pilot, lambda: ctl.snapshot().job == "finished")
            await pilot.pause(0.3)  # let the 5 Hz refresh render the final state
            text = str(app.query_one("#job-lines").render())
            assert "acked 5/5" in text
            await pilot.press("q")
    ends = [tuple(round(c, 3) for c in r["end"]) for r in sim.executed if r["mode"] == "G1"]
    # the jog moved machine X to -1 and the program zeroed G54 there: the square is offset by -1 in X
    assert ends[-4:] == [(-6.0, 0.0, 0.0), (-6.0, -5.0, 0.0), (-1.0, -5.0, 0.0), (-1.0, 0.0, 0.0)]


async def test_tui_refuses_a_program_outside_the_envelope(tmp_path: Path) -> None:
    prog = tmp_path / "outside.nc"
    prog.write_text("G21 G90\nG1 X-10 F3000\nG1 X25\n")  # X +25 mm: past Grbl's machine zero
    with running_simulator(time_scale=20.0, settings=FAST) as sim:
        app, ctl = _app(sim.path, prog)
        async with app.run_test() as pilot:
            await _until(pilot, lambda: app.connected and ctl.snapshot().state == "Idle")
            await pilot.press("s")
            log = app.query_one("#log")
            await _until(pilot, lambda: any("refused" in str(line) for line in log.lines))
            assert any("line 3" in str(line) for line in log.lines)
            await pilot.pause(0.5)
            assert ctl.snapshot().job == "none"
            await pilot.press("q")
    assert [r for r in sim.executed if r["mode"] in ("G0", "G1")] == []


async def test_tui_feed_hold_reaches_the_controller(tmp_path: Path) -> None:
    prog = tmp_path / "long.nc"
    prog.write_text("G21 G90\nG1 X-150 F600\n")
    with running_simulator(time_scale=5.0, settings=FAST) as sim:
        app, ctl = _app(sim.path, prog)
        async with app.run_test() as pilot:
            await _until(pilot, lambda: app.connected and ctl.snapshot().state == "Idle")
            await pilot.press("s")
            await _until(pilot, lambda: ctl.snapshot().state == "Run")
            await pilot.press("space")
            await _until(pilot, lambda: ctl.snapshot().state == "Hold:0")
            x_held = ctl.snapshot().mpos[0]  # type: ignore[index]
            await pilot.pause(0.5)
            assert ctl.snapshot().mpos[0] == x_held and x_held > -150.0  # type: ignore[index]
            await pilot.press("x")
            await _until(pilot, lambda: ctl.snapshot().job == "stopped")
            await pilot.press("q")
