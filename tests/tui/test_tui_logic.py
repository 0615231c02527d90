"""Pure parts of the TUI: the interlock, the jog bound, the cut gate, the toolpath figures (analytic)."""

from __future__ import annotations

import math

import pytest

from cellctl.machine import AlarmInfo, MachineSnapshot
from cellctl.profile import MachineProfile
from cellctl.tui.render import profile_blocks, toolpath_picture, toolpath_stats
from cellctl.tui.safety import CutGate, Interlock, alarm_advice, jog_delta

ENV = MachineProfile().envelope     # x, y, z in -200 .. 0 mm


def test_interlock_latches_until_rearm_and_the_alarm_has_cleared() -> None:
    lock = Interlock()
    alarm = MachineSnapshot(link="connected", state="Alarm", last_alarm=AlarmInfo(2, "soft limit"))
    idle = MachineSnapshot(link="connected", state="Idle")
    lock.observe(alarm)
    assert "alarm 2" in (lock.why_locked() or "")
    lock.observe(idle)                              # the alarm went away by itself: still locked
    assert lock.why_locked() is not None
    lock.rearm()
    lock.observe(alarm)                             # the unlock has not landed yet: not latched again
    assert not lock.locked and lock.why_locked(alarm) is not None   # but the live state still refuses motion
    lock.observe(idle)
    assert lock.why_locked(idle) is None
    lock.observe(MachineSnapshot(link="link lost", state="Idle"))
    assert "link" in (lock.why_locked() or "")


def test_alarm_advice_names_grbl_actions_only_for_grbl() -> None:
    snap = MachineSnapshot(link="connected", state="Alarm", last_alarm=AlarmInfo(1, "Hard limit triggered."))
    assert "home (h)" in alarm_advice(snap) and "limit switch" in alarm_advice(snap)
    assert "limit switch" not in alarm_advice(snap, grbl=False)
    assert alarm_advice(MachineSnapshot(link="connected", state="Idle", last_alarm=snap.last_alarm)) == ""


def test_jog_is_one_bounded_step_inside_the_envelope() -> None:
    assert jog_delta(10.0, (1, 0, -1), (-50.0, -50.0, -50.0), ENV) == (10.0, 0.0, -10.0)
    with pytest.raises(ValueError, match="outside 0..10"):
        jog_delta(25.0, (1, 0, 0), (-50.0, -50.0, -50.0), ENV)
    with pytest.raises(ValueError, match="leave the envelope"):
        jog_delta(1.0, (0, 1, 0), (-50.0, -0.5, -50.0), ENV)
    with pytest.raises(ValueError, match="not known"):
        jog_delta(1.0, (0, 1, 0), None, ENV)


def test_cut_gate_opens_for_the_dry_run_program_only() -> None:
    gate = CutGate()
    assert gate.why_not("a" * 64) is not None
    gate.record("a" * 64, True)
    assert gate.why_not("a" * 64) is None and gate.why_not("b" * 64) is not None
    gate.record("a" * 64, False)
    assert gate.why_not("a" * 64) is not None


def test_toolpath_figures_of_a_square_and_a_circle() -> None:
    prof = MachineProfile()
    text = ("G21 G90 G54\nG0 Z5\nG0 X10 Y10\nG1 Z-1 F300\nG1 X40 F1200\nG1 Y40\nG1 X10\nG1 Y10\nG0 Z5\n"
            "G0 X70 Y25\nG1 Z-1 F300\nG2 X70 Y25 I10 J0 F1200\nG0 Z5\n")
    blocks = profile_blocks(text, prof)
    st = toolpath_stats(blocks, None)
    # feed: two plunges of 6 mm, the square 4 x 30 mm, the circle 2 pi 10 mm
    assert st.feed_mm == pytest.approx(12 + 120 + 2 * math.pi * 10, abs=0.05)
    # rapids: work origin at safe Z (0, 0, 5) -> (10, 10); up 6; (10, 10) -> (70, 25); up 6
    assert st.rapid_mm == pytest.approx(math.hypot(10, 10) + 6 + math.hypot(60, 15) + 6, abs=1e-6)
    assert st.entries == 2
    img = toolpath_picture(blocks, (120, 80))
    assert img.size == (120, 80) and len(set(img.getdata())) > 3    # drawn, in more than one colour
