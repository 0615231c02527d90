"""Every fault the simulator can inject: detected, reported, nothing lost, nothing run twice."""

from __future__ import annotations

import time

import pytest

from cellctl.machine import JOB_ALARM, JOB_ERROR, JOB_FINISHED, JOB_LINK_LOST, Job
from drivers.grbl.program import clean_program

from .conftest import (assert_prefix_once, assert_prefix_skipping, controller, digits_program, executed_blocks, expected_blocks, run_job,
                       zigzag)


def test_close_link_after_n_lines_is_link_lost_and_nothing_more_is_sent(sim_factory) -> None:
    sim = sim_factory(time_scale=50.0, faults={"close_after_lines": 700})
    prog = zigzag(1500)
    with controller(sim.path) as ctl:
        snap = run_job(ctl, prog)
        assert snap.job == JOB_LINK_LOST and snap.link == "link lost"
        assert "link lost" in snap.message
        with pytest.raises(Exception):
            ctl.start(Job(clean_program(prog), len(prog))).result(5)   # not re-armed: refused
    assert sim.faults.fired and sim.snapshot()["lines_received"] == 700
    k = assert_prefix_once(executed_blocks(sim.executed), expected_blocks(prog))
    assert k <= 700 and snap.lines_acked <= 700


def test_controller_reset_mid_job_is_reported_and_halts(sim_factory) -> None:
    sim = sim_factory(time_scale=5.0, faults={"reset_at_line": 200})
    prog = zigzag(600, feed=3000.0, step=1.0)
    with controller(sim.path) as ctl:
        snap = run_job(ctl, prog)
        time.sleep(0.3)
        snap = ctl.snapshot()
    assert snap.job in (JOB_ALARM, JOB_ERROR)
    assert "reset" in snap.message.lower()
    assert snap.last_alarm is not None and snap.last_alarm.code == 3
    k = assert_prefix_once(executed_blocks(sim.executed), expected_blocks(prog), partial_last=True)
    assert k < 200


def test_error_on_line_k_stops_at_first_error_with_its_line_and_text(sim_factory) -> None:
    sim = sim_factory(time_scale=5.0, faults={"error_at_line": (150, 33)})
    prog = zigzag(600, feed=3000.0, step=1.0)
    with controller(sim.path) as ctl:
        snap = run_job(ctl, prog)
    assert snap.job == JOB_ERROR
    assert [(e.line, e.code) for e in snap.errors] == [(150, 33)]
    assert "target" in snap.errors[0].text.lower()
    executed = executed_blocks(sim.executed)
    assert 150 not in [line for line, _ in executed]
    assert_prefix_skipping(executed, expected_blocks(prog), 150, max_gap=1)


@pytest.mark.parametrize("fault", ["drop_byte_at", "garble_byte_at"])
def test_dropped_or_garbled_byte_is_detected_never_silently_executed(sim_factory, fault: str) -> None:
    sim = sim_factory(time_scale=20.0)
    prog = digits_program(1200)
    with controller(sim.path) as ctl:
        ctl.start(Job(clean_program(prog), len(prog))).result(10)
        ctl.wait(lambda s: s.lines_acked > 100, 60)
        at = sim.controller.bytes_received + 300
        if fault == "garble_byte_at":
            sim.faults.garble_mask = 0x40
        setattr(sim.faults, fault, at)
        snap = ctl.wait(lambda s: s.job in ("finished", "error", "alarm", "link lost", "stopped"), 120)
    assert sim.faults.fired, "fault did not fire"
    executed = executed_blocks(sim.executed)
    expected = expected_blocks(prog)
    if snap.job == JOB_FINISHED:
        # the byte hit a real-time '?' (harmless): then everything must have run exactly as written
        assert executed == expected
    elif snap.job == JOB_ALARM:
        # the garbled byte became a real-time 0x18 ('X' ^ 0x40): a reset in motion, reported as ALARM:3
        assert snap.last_alarm is not None and snap.last_alarm.code == 3
        assert_prefix_once(executed, expected, partial_last=True)
    else:
        assert snap.job == JOB_ERROR and snap.errors, snap.message
        bad = snap.errors[0].line
        # what ran is the program without the corrupted line, each line once and in order; lines that sat in
        # the RX buffer behind it may have run before the feed hold landed (the firmware's caveat)
        assert_prefix_skipping(executed, expected, bad)
        assert bad not in [line for line, _ in executed if line <= bad]


def test_stall_shorter_than_timeout_is_reported_and_job_completes(sim_factory) -> None:
    sim = sim_factory(time_scale=50.0, faults={"stall": (300, 1.5)})
    prog = zigzag(800)
    with controller(sim.path, status_timeout=5.0) as ctl:
        snap = run_job(ctl, prog)
        events = ctl.backend.events
    assert snap.job == JOB_FINISHED, snap.message
    assert any("silent" in e for e in events), events
    assert executed_blocks(sim.executed) == expected_blocks(prog)


def test_stall_longer_than_timeout_is_link_lost(sim_factory) -> None:
    sim = sim_factory(time_scale=50.0, faults={"stall": (300, 4.0)})
    prog = zigzag(800)
    with controller(sim.path, status_timeout=1.5) as ctl:
        snap = run_job(ctl, prog)
    assert snap.job == JOB_LINK_LOST and "no status reply" in snap.message
    assert_prefix_once(executed_blocks(sim.executed), expected_blocks(prog))


def test_swallowed_ok_is_detected_and_nothing_runs_twice(sim_factory) -> None:
    sim = sim_factory(time_scale=50.0, faults={"swallow_ok_at_line": 400})
    prog = zigzag(800)
    with controller(sim.path, lost_ok_s=1.0) as ctl:
        snap = run_job(ctl, prog)
        events = ctl.backend.events
    assert snap.job == JOB_FINISHED, snap.message
    assert "ok(s) lost" in snap.message and any("no ok for line" in e for e in events)
    assert executed_blocks(sim.executed) == expected_blocks(prog)
