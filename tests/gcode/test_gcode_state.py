"""ModalState: the $G report, and restore_lines re-creating a state on a freshly reset controller."""

from __future__ import annotations

import pytest
from hypothesis import given, settings, strategies as st

from cellctl.gcode import Interpreter, ModalState


def apply(lines: list[str]) -> Interpreter:
    it = Interpreter()
    for n, line in enumerate(lines, 1):
        it.execute(line, n)
    return it


states = st.builds(
    ModalState,
    motion=st.sampled_from(["G0", "G1", "G80"]),
    plane=st.sampled_from(["G17", "G18", "G19"]),
    units=st.sampled_from(["G20", "G21"]),
    distance=st.sampled_from(["G90", "G91"]),
    feed_mode=st.sampled_from(["G93", "G94"]),
    wcs=st.sampled_from(["G54", "G55", "G56", "G57", "G58", "G59"]),
    spindle=st.sampled_from(["M3", "M4", "M5"]),
    coolant=st.sampled_from(["M9", "M7", "M8", "M7 M8"]),
    feed=st.one_of(st.just(0.0), st.floats(0.5, 20000).map(lambda f: round(f, 3))),
    speed=st.one_of(st.just(0.0), st.floats(1, 30000).map(lambda f: round(f, 2))),
    tool=st.integers(0, 255),
)


@settings(max_examples=300, deadline=None)
@given(states)
def test_restore_lines_recreate_the_state(state: ModalState) -> None:
    it = apply(state.restore_lines())
    got = it.state
    assert got.feed == pytest.approx(state.feed, abs=1e-4)
    assert got.speed == pytest.approx(state.speed, abs=1e-4)
    assert got.__class__(**{**got.__dict__, "feed": state.feed, "speed": state.speed}) == state


@pytest.mark.parametrize("motion", ["G2", "G3"])
def test_arc_modes_fall_back_to_g1_and_the_next_line_names_them(motion: str) -> None:
    state = ModalState(motion=motion, feed=300.0)
    it = apply(state.restore_lines())
    assert it.state.motion == "G1" and it.state.feed == 300.0
    it.execute(f"{motion} X2 Y0 I1 J0", 1)
    assert it.state == state


def test_every_restore_line_is_valid_alone_on_a_fresh_controller() -> None:
    state = ModalState(motion="G1", units="G20", distance="G91", feed_mode="G93", wcs="G57", spindle="M4",
                       coolant="M7 M8", feed=2.0, speed=900.0, tool=4)
    for line in state.restore_lines():
        Interpreter().execute(line, 1)  # raises on any invalid line


def test_gc_report_formats() -> None:
    s = ModalState(motion="G80", wcs="G59", plane="G19", units="G20", distance="G91", feed_mode="G93",
                   spindle="M4", coolant="M8", feed=12.4, speed=999.5, tool=7)
    assert s.gc_report() == "[GC:G80 G59 G19 G20 G91 G93 M4 M8 T7 F12 S1000]"
