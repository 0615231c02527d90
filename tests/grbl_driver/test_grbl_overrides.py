"""Override stepping against a model of Grbl's merged override flags (pure)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from cellctl.machine.overrides import OverrideStepper

#: Grbl 1.1h's override bytes as its documentation gives them (doc/markdown/commands.md, "Real-time
#: commands"; /work/shared/reference/grbl-protocol.md): feed 0x90 100 %, 0x91/0x92 +/-10 %, 0x93/0x94
#: +/-1 %; rapid 0x95/0x96/0x97 100/50/25 %; spindle 0x99 100 %, 0x9A/0x9B +/-10 %, 0x9C/0x9D +/-1 %.
#: Feed and spindle are clamped to 10..200 % (config.h MIN/MAX_*_OVERRIDE).
GRBL_STEPS = {"feed": {0x90: None, 0x91: 10, 0x92: -10, 0x93: 1, 0x94: -1},
              "spindle": {0x99: None, 0x9A: 10, 0x9B: -10, 0x9C: 1, 0x9D: -1}}
GRBL_RAPID = {0x95: 100, 0x96: 50, 0x97: 25}


def grbl_applies(kind: str, value: int, byte: int) -> int:
    """What Grbl does with one override byte; a byte it does not know for that override fails the test."""
    if kind == "rapid":
        return GRBL_RAPID[byte]
    step = GRBL_STEPS[kind][byte]
    return 100 if step is None else max(10, min(200, value + step))


def run(stepper: OverrideStepper, kind: str, start: int, merge_every: int = 1) -> tuple[int, int]:
    """Drive to the target; the 'controller' applies bytes, reporting Ov every 0.2 s. Returns (value, bytes)."""
    value, sent, t = start, 0, 0.0
    stepper.expect[{"feed": 0, "rapid": 1, "spindle": 2}[kind]] = start
    while stepper.targets and t < 60:
        b = stepper.next_byte(t)
        if b is not None:
            sent += 1
            value = grbl_applies(kind, value, b[0])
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
