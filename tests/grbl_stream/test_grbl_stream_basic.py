"""Streaming over a real pty against the simulator: the program executes exactly as written."""

from __future__ import annotations

import time

from cellctl.machine import JOB_FINISHED, JOB_STOPPED

from .conftest import (assert_prefix_once, controller, executed_blocks, expected_blocks, run_job, zigzag)


def test_5000_lines_zero_errors_and_executed_log_equals_program(sim_factory) -> None:
    sim = sim_factory(time_scale=50.0)
    prog = zigzag(5000)
    with controller(sim.path) as ctl:
        snap = run_job(ctl, prog)
    assert snap.job == JOB_FINISHED, snap.message
    assert snap.errors == () and snap.lines_acked == 5000 and snap.progress == 1.0
    assert executed_blocks(sim.executed) == expected_blocks(prog)
    assert sim.snapshot()["rx_dropped"] == 0        # the window never overfilled the 128-byte buffer


def test_hold_stops_motion_and_resume_finishes_exactly(sim_factory) -> None:
    sim = sim_factory(time_scale=2.0)
    prog = zigzag(300, feed=3000.0, step=1.0)
    with controller(sim.path) as ctl:
        from cellctl.machine import Job
        from drivers.grbl.program import clean_program
        ctl.start(Job(clean_program(prog), len(prog))).result(10)
        ctl.wait(lambda s: s.lines_acked > 40 and s.state == "Run", 60)
        ctl.hold().result(5)
        held = ctl.wait(lambda s: s.state == "Hold:0", 30)
        time.sleep(0.5)
        still = ctl.wait(lambda s: s.state == "Hold:0" and s.mpos is not None, 5)
        time.sleep(0.5)
        # Hold:0 is reported once the hold is complete: from then on the position does not change
        assert ctl.snapshot().mpos == still.mpos == held.mpos
        n_exec = len(sim.executed)
        time.sleep(0.3)
        assert len(sim.executed) == n_exec         # nothing completes while held
        ctl.resume().result(5)
        snap = ctl.wait(lambda s: s.job in ("finished", "error", "alarm", "link lost", "stopped"), 120)
    assert snap.job == JOB_FINISHED, snap.message
    assert executed_blocks(sim.executed) == expected_blocks(prog)


def test_operator_soft_reset_mid_job_stops_and_nothing_runs_twice(sim_factory) -> None:
    sim = sim_factory(time_scale=2.0)
    prog = zigzag(400, feed=3000.0, step=1.0)
    with controller(sim.path) as ctl:
        from cellctl.machine import Job
        from drivers.grbl.program import clean_program
        ctl.start(Job(clean_program(prog), len(prog))).result(10)
        ctl.wait(lambda s: s.lines_acked > 40 and s.state == "Run", 60)
        ctl.reset().result(5)
        snap = ctl.wait(lambda s: s.job == JOB_STOPPED, 30)
        time.sleep(0.5)
        snap = ctl.snapshot()
        assert snap.last_alarm is not None and snap.last_alarm.code == 3      # reset while moving
        assert "reset" in snap.last_alarm.text.lower()
    k = assert_prefix_once(executed_blocks(sim.executed), expected_blocks(prog), partial_last=True)
    assert 0 < k < len(expected_blocks(prog))


def test_grblhal_sized_rx_buffer_1024(sim_factory) -> None:
    sim = sim_factory(time_scale=50.0, rx_buffer=1024)
    prog = zigzag(1500)
    with controller(sim.path, rx_size=1024) as ctl:
        snap = run_job(ctl, prog)
    assert snap.job == JOB_FINISHED and not snap.errors
    assert sim.snapshot()["rx_dropped"] == 0
    assert executed_blocks(sim.executed) == expected_blocks(prog)


def test_window_larger_than_the_controller_buffer_is_caught_not_silent(sim_factory) -> None:
    """Negative control for the test above: a sender that over-counts the RX buffer overfills it, Grbl
    drops bytes, and the program does not run as written (mangled lines give error:N and halt the job;
    some may run as different valid moves first — why the window must match the firmware's buffer)."""
    sim = sim_factory(time_scale=50.0, rx_buffer=128)
    prog = zigzag(1500)
    with controller(sim.path, rx_size=512) as ctl:
        snap = run_job(ctl, prog)
    assert sim.snapshot()["rx_dropped"] > 0
    assert snap.job != JOB_FINISHED or snap.errors
    executed = executed_blocks(sim.executed)
    expected = expected_blocks(prog)
    ok = 0
    while ok < len(executed) and executed[ok] == expected[ok]:
        ok += 1
    assert ok < len(expected)
