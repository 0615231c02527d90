"""The Cut screen against the GRBL simulator over a real pty (Textual Pilot, headless).

Expected positions come from the simulator's executed-block log, never from the UI's own state.
"""

from __future__ import annotations

from pathlib import Path

from simulators.grbl.testing import running_simulator
from tests.tui.tuikit import FAST, dry_run_then_cut, machine_app, status_text, until

SQUARE = "G21 G90 G10 L20 P1 X0 Y0\nG1 X-5 Y0 F3000\nG1 X-5 Y-5\nG1 X0 Y-5\nG1 X0 Y0\n"


def _moves(sim) -> list[dict]:  # type: ignore[no-untyped-def]
    return [r for r in sim.executed if r["mode"] in ("G0", "G1", "G2", "G3", "$J")]


async def test_jog_dry_run_confirm_and_cut(tmp_path: Path) -> None:
    prog = tmp_path / "square.nc"
    prog.write_text(SQUARE)
    with running_simulator(time_scale=20.0, settings=FAST) as sim:
        app, ctl = machine_app(sim.path, program=prog)
        async with app.run_test() as pilot:
            await until(pilot, lambda: app.connected and ctl.snapshot().state == "Idle")
            await pilot.press("s")                      # no dry run yet: refused, nothing moves
            await pilot.pause(0.2)
            assert "needs a passed dry run" in app.message
            await pilot.press("left")                   # one jog step: X -1 mm
            await until(pilot, lambda: len(_moves(sim)) == 1 and ctl.snapshot().state == "Idle", what="jog")
            await pilot.press("j", "j", "j")            # 1 -> 10 -> 0.1 -> 1 mm
            await pilot.press("d")                      # dry run ($C check mode): executes nothing
            await until(pilot, lambda: "dry run of square.nc: passed" in app.message, what="dry run")
            assert len(_moves(sim)) == 1
            await pilot.press("s")                      # asks first; n declines
            await pilot.pause(0.1)
            assert "REAL cut" in str(app.screen.query_one("#question").render())
            await pilot.press("n")
            await pilot.pause(0.3)
            assert len(_moves(sim)) == 1 and ctl.snapshot().job != "running"
            await pilot.press("s", "y")
            await until(pilot, lambda: ctl.snapshot().job == "finished", what="cut finished")
            await pilot.pause(0.3)
            assert "acked 5/5" in str(app.screen.query_one("#job-lines").render())
            await pilot.press("q")
    ends = [tuple(round(c, 3) for c in r["end"]) for r in _moves(sim)]
    assert ends == [(-1.0, 0.0, 0.0), (-6.0, 0.0, 0.0), (-6.0, -5.0, 0.0), (-1.0, -5.0, 0.0), (-1.0, 0.0, 0.0)]


async def test_changed_program_needs_a_new_dry_run(tmp_path: Path) -> None:
    prog = tmp_path / "p.nc"
    prog.write_text(SQUARE)
    with running_simulator(time_scale=20.0, settings=FAST) as sim:
        app, ctl = machine_app(sim.path, program=prog)
        async with app.run_test() as pilot:
            await until(pilot, lambda: app.connected and ctl.snapshot().state == "Idle")
            await pilot.press("d")
            await until(pilot, lambda: "passed" in app.message)
            prog.write_text(SQUARE.replace("X-5", "X-6"))   # edited after its dry run
            await pilot.press("s")
            await pilot.pause(0.2)
            assert "needs a passed dry run" in app.message
            await pilot.press("q")
    assert _moves(sim) == []


async def test_refuses_a_program_outside_the_envelope(tmp_path: Path) -> None:
    prog = tmp_path / "outside.nc"
    prog.write_text("G21 G90\nG1 X-10 F3000\nG1 X25\n")  # X +25 mm: past Grbl's machine zero
    with running_simulator(time_scale=20.0, settings=FAST) as sim:
        app, ctl = machine_app(sim.path, program=prog)
        async with app.run_test() as pilot:
            await until(pilot, lambda: app.connected and ctl.snapshot().state == "Idle")
            await pilot.press("d")
            await until(pilot, lambda: "line 3" in app.message, what="refusal")
            await pilot.press("s")
            await pilot.pause(0.2)
            assert "needs a passed dry run" in app.message
            await pilot.press("q")
    assert _moves(sim) == []


async def test_hold_resume_stop_then_nothing_more_runs(tmp_path: Path) -> None:
    """space holds whatever has focus; r resumes; after x the simulator executes nothing more."""
    prog = tmp_path / "long.nc"
    prog.write_text("G21 G90\n" + "".join(f"G1 X{-100 * (i % 2) - 1:.0f} Y{-i:.0f} F1500\n" for i in range(1, 41)))
    with running_simulator(time_scale=5.0, settings=FAST) as sim:
        app, ctl = machine_app(sim.path, program=prog)
        async with app.run_test() as pilot:
            await dry_run_then_cut(pilot, app, ctl)
            app.screen.query_one("#program").focus()     # focus elsewhere: space is a priority binding
            await pilot.press("space")
            await until(pilot, lambda: ctl.snapshot().state == "Hold:0", what="held")
            held_at = ctl.snapshot().mpos
            await pilot.pause(0.5)
            assert ctl.snapshot().mpos == held_at
            await pilot.press("r")
            await until(pilot, lambda: ctl.snapshot().state == "Run", what="resumed")
            await until(pilot, lambda: len(_moves(sim)) >= 3, what="three moves")
            await pilot.press("x")
            await until(pilot, lambda: ctl.snapshot().job == "stopped", what="stopped")
            n_stop = len(_moves(sim))
            await pilot.pause(1.5)                       # the simulator runs on: it must execute nothing
            assert len(_moves(sim)) == n_stop < 40
            await pilot.press("q")
    assert len(_moves(sim)) == n_stop


async def test_alarm_shown_in_words_locks_until_rearm(tmp_path: Path) -> None:
    """ctrl+x during motion gives Grbl's alarm 3; the UI says what to do and moves nothing until a."""
    prog = tmp_path / "long.nc"
    prog.write_text("G21 G90\nG1 X-150 F600\n")
    with running_simulator(time_scale=5.0, settings=FAST) as sim:
        app, ctl = machine_app(sim.path, program=prog)
        async with app.run_test() as pilot:
            await dry_run_then_cut(pilot, app, ctl)
            await pilot.press("ctrl+x")
            await until(pilot, lambda: ctl.snapshot().state.startswith("Alarm"), what="alarm")
            await pilot.pause(0.3)
            text = status_text(app)
            assert "ALARM 3" in text and "home (h)" in text
            n = len(_moves(sim))
            await pilot.press("left", "h")              # refused: locked
            await pilot.pause(0.5)
            assert "re-arm (a)" in app.message and len(_moves(sim)) == n
            await pilot.press("a")
            await until(pilot, lambda: ctl.snapshot().state == "Idle", what="unlocked")
            await pilot.pause(0.3)
            assert "ALARM" not in status_text(app)
            await pilot.press("left")
            await until(pilot, lambda: len(_moves(sim)) == n + 1, what="jog after re-arm")
            await pilot.press("q")


async def test_quit_during_a_job_holds_first_then_asks(tmp_path: Path) -> None:
    prog = tmp_path / "long.nc"
    prog.write_text("G21 G90\nG1 X-150 F600\n")
    with running_simulator(time_scale=5.0, settings=FAST) as sim:
        app, ctl = machine_app(sim.path, program=prog)
        async with app.run_test() as pilot:
            await dry_run_then_cut(pilot, app, ctl)
            await pilot.press("q")
            await until(pilot, lambda: ctl.snapshot().state == "Hold:0", what="held before asking")
            assert "Quit?" in str(app.screen.query_one("#question").render())
            await pilot.press("n")                     # stay: still held, r resumes
            await pilot.pause(0.2)
            assert ctl.snapshot().state == "Hold:0" and app.is_running
            await pilot.press("q", "y")
            await pilot.pause(0.5)
        assert ctl.snapshot().job == "stopped" or ctl.snapshot().link == "closed"
    x_end = [r for r in sim.executed if r["mode"] == "G1"]
    assert not x_end or x_end[-1]["end"][0] > -150.0   # the long move never completed
