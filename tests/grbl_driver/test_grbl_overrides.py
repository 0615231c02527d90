"""Override stepping against a model of Grbl's merged override flags (pure)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from cellctl.machine.overrides import OverrideStepper, apply_override


def run(stepper: OverrideStepper, kind: str, start: int, merge_every: int = 1) -> tuple[int, int]:
    """Drive to the target; the 'controller' applies bytes, reporting Ov every 0.2 s. Returns (value, bytes)."""
    value, sent, t = start, 0, 0.0
    stepper.expect[{"feed": 0, "rapid": 1, "spindle": 2}[kind]] = start
    while stepper.targets and t < 60:
        b = stepper.next_byte(t)
        if b is not None:
            sent += 1
            value = apply_override(kind, value, b[0])
        if round(t * 1000) % 200 == 0:
            ov = [100, 100, 100]
            ov[{"feed": 0, "rapid": 1, "spindle": 2}[kind]] = value
            stepper.sync(tuple(ov), t)  # type: ignore[arg-type]
        t += 0.01
    return value, sent


@given(st.sampled_from(["feed", "spindle"]), st.integers(10, 200), st.integers(10, 200))
def test_reaches_any_target_from_any_value(kind: str, start: int, target: int) -> None:
    s = OverrideStepper()
    s.aim(kind, target)
    value, sent = run(s, kind, start)
    assert value == target and not s.targets
    assert sent <= 1 + 10 + 9


def test_bytes_are_spaced_so_grbl_cannot_merge_them() -> None:
    s = OverrideStepper(spacing_s=0.03)
    s.aim("feed", 130)
    assert s.next_byte(0.0) == b"\x91"
    assert s.next_byte(0.01) is None           # too soon: would merge with the first
    assert s.next_byte(0.031) == b"\x91"


def test_resync_corrects_a_lost_step() -> None:
    s = OverrideStepper()
    s.aim("feed", 120)
    s.next_byte(0.0)
    s.next_byte(0.05)                          # the stepper believes 120
    s.sync((110, 100, 100), 1.0)               # the controller merged one: 110
    assert s.targets == {"feed": 120} and s.next_byte(1.0) == b"\x91"
    s.sync((120, 100, 100), 2.0)
    assert not s.targets


def test_rapid_and_bad_values() -> None:
    s = OverrideStepper()
    s.aim("rapid", 25)
    assert s.next_byte(0.0) == b"\x97"
    with pytest.raises(ValueError):
        s.aim("rapid", 30)
    with pytest.raises(ValueError):
        s.aim("laser", 50)
