"""Interpreter semantics against Grbl 1.1h gc_execute_line: modes, offsets, errors, program end."""

from __future__ import annotations

import math

import pytest

from cellctl.errors import GcodeError
from cellctl.gcode import Interpreter, ModalState



def approx3(v, tol: float = 1e-9):
    return pytest.approx(v, abs=tol)


# ---------------------------------------------------------------- motion and modes
def test_rapid_and_feed_moves_carry_machine_coordinates_and_feed(run) -> None:
    it, blocks = run(["G0 X10 Y5", "G1 X20 F600", "Y15"])
    assert [b.kind for b in blocks] == ["rapid", "line", "line"]
    assert blocks[0].start == (0, 0, 0) and blocks[0].end == (10, 5, 0) and blocks[0].feed == 0
    assert blocks[1].feed == 600 and blocks[2].feed == 600  # F is modal
    assert blocks[2].end == (20, 15, 0) and blocks[2].line == 3
    assert it.state.motion == "G1"


def test_n_word_names_the_block(run) -> None:
    _, blocks = run(["N120 G0 X1"])
    assert blocks[0].line == 120


def test_incremental_and_absolute(run) -> None:
    it, blocks = run(["G91 G0 X1 Y1", "X1", "G90 X0"])
    assert [b.end for b in blocks] == [(1, 1, 0), (2, 1, 0), (0, 1, 0)]


def test_inches_convert_positions_feeds_and_offsets_to_mm(run) -> None:
    it, blocks = run(["G20 G1 X1 Y2 F10", "G2 X3 Y2 I1 J0"])
    assert blocks[0].end == approx3((25.4, 50.8, 0))
    assert blocks[0].feed == pytest.approx(254.0)
    assert it.state.feed == pytest.approx(254.0) and it.state.units == "G20"
    assert blocks[1].center == approx3((50.8, 50.8, 0))
    assert it.state.gc_report() == "[GC:G2 G54 G17 G20 G90 G94 M5 M9 T0 F254 S0]"


def test_planes_select_arc_axes(run) -> None:
    _, b = run(["G18 G2 X10 Z0 I5 K0 F100"])  # ZX plane: centre offset along X (I)
    assert b[0].center == approx3((5, 0, 0)) and b[0].plane == "G18"
    _, b = run(["G19 G3 Y0 Z10 J0 K5 F100"])
    assert b[0].center == approx3((0, 0, 5)) and b[0].plane == "G19"


def test_dwell_block_seconds(run) -> None:
    _, b = run(["G0 X3", "G4 P1.5"])
    assert b[1].kind == "dwell" and b[1].dwell == 1.5 and b[1].start == b[1].end == (3, 0, 0)


def test_spindle_coolant_tool_and_report(run) -> None:
    it, _ = run(["M3 S1200", "M8", "M7"])
    assert it.state.spindle == "M3" and it.state.speed == 1200 and it.state.coolant == "M7 M8"
    assert it.state.gc_report() == "[GC:G0 G54 G17 G21 G90 G94 M3 M7 M8 T0 F0 S1200]"
    it.execute("M9 M4")
    assert it.state.coolant == "M9" and it.state.spindle == "M4"
    it.execute("T3")
    assert it.state.tool == 3
    it.execute("G0 X1")  # Grbl 1.1h copies the block's T (0 when absent) into the state
    assert it.state.tool == 0


def test_default_report_matches_grbl(run) -> None:
    assert ModalState().gc_report() == "[GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]"
    it, _ = run(["G1 F400.5"])
    assert it.state.gc_report().endswith("F401 S0]")  # printFloat rounds halves up


def test_ignored_and_noop_codes(run) -> None:
    it, b = run(["G40 G61 G91.1 G49", "M1"])
    assert b == [] and it.state == ModalState()


def test_g80_cancels_motion_and_rejects_axis_words(run, error_code) -> None:
    it, _ = run(["G80"])
    assert it.state.motion == "G80"
    assert error_code("X1", ["G80"]) == 31


# ---------------------------------------------------------------- offsets
def test_wcs_g10_l2_and_selection(run) -> None:
    it = Interpreter(wcs={"G55": (-100.0, -50.0, 0.0)})
    _, b = run(["G10 L2 P1 X-10 Y-20", "G0 X0 Y0", "G55 X1 Y1"], it)
    assert it.wcs["G54"] == (-10, -20, 0)
    assert b[0].end == (-10, -20, 0) and b[0].wco == (-10, -20, 0)
    assert b[1].end == (-99, -49, 0) and b[1].wco == (-100, -50, 0)
    assert it.work_position() == approx3((1, 1, 0))


def test_g10_l20_sets_current_point(run) -> None:
    it, _ = run(["G0 X30 Y40", "G10 L20 P2 X0 Y10"])
    assert it.wcs["G55"] == (30, 30, 0)
    it.execute("G55")
    assert it.work_position() == approx3((0, 10, 0))


def test_g10_p0_is_the_active_system_and_missing_p_too(run) -> None:
    it, _ = run(["G56", "G10 L2 P0 X5", "G10 L2 Y6"])
    assert it.wcs["G56"] == (5, 6, 0)


def test_g92_offsets_and_g92_1_clears(run) -> None:
    it, b = run(["G0 X10 Y10", "G92 X0 Y0", "G0 X5"])
    assert it.g92 == (10, 10, 0) and b[1].end == (15, 10, 0) and b[1].wco == (10, 10, 0)
    it.execute("G92.1")
    assert it.g92 == (0, 0, 0) and it.work_position() == (15, 10, 0)


def test_g53_is_machine_coordinates_and_non_modal(run, error_code) -> None:
    it = Interpreter(wcs={"G54": (-100.0, -100.0, 0.0)})
    _, b = run(["G91", "G53 G0 X-5 Y-6", "G0 X1"], it)
    assert b[0].end == (-5, -6, 0)  # G53 ignores G91 and the offsets
    assert b[1].end == (-4, -6, 0)  # next line is incremental again
    assert error_code("G53 X1", ["G2 X0 Y0 I1 J0 F10"]) == 30


def test_g28_g30_stored_positions_and_intermediate_point(run) -> None:
    it, b = run(["G0 X10 Y10 Z-1", "G28.1", "G0 X50 Y50 Z0", "G28 Z5"])
    assert it.g28 == (10, 10, -1)
    assert [x.mode for x in b[-2:]] == ["G28", "G28"]
    assert b[-2].end == (50, 50, 5)      # intermediate point, work coordinates
    assert b[-1].end == (50, 50, -1)     # only Z goes to the stored position
    assert it.position == (50, 50, -1)
    it.execute("G30")
    assert it.position == (0, 0, 0)      # G30 default is machine zero; no axis words: straight there


def test_g43_1_tool_length_offset_in_wco(run, error_code) -> None:
    it, b = run(["G43.1 Z-2", "G0 Z0"])
    assert it.tlo == -2 and b[0].end == (0, 0, -2) and b[0].wco == (0, 0, -2)
    assert error_code("G43.1 X1") == 37


# ---------------------------------------------------------------- G93 inverse time
def test_g93_inverse_time_becomes_mm_per_min(run, error_code) -> None:
    it, b = run(["G93 G1 X30 F2"])  # 30 mm in 1/2 min
    assert b[0].feed == pytest.approx(60.0)
    assert error_code("G1 X40", ["G93 G1 X30 F2"]) == 22  # F needed on every G93 feed move
    it, b = run(["G93 G2 X20 Y0 I10 J0 F1"])  # half circle r=10 in 1 min
    assert b[0].feed == pytest.approx(math.pi * 10)
    _, b = run(["G93 G0 X5"])  # rapids do not need F
    assert b[0].kind == "rapid"


def test_g93_to_g94_needs_new_feed(error_code) -> None:
    assert error_code("G94 G1 X1", ["G1 F100 X0", "G93 G1 X1 F1"]) == 22
    assert error_code("G94 G1 X1 F50", ["G93 G1 X1 F1"]) is None


# ---------------------------------------------------------------- program flow
def test_m0_pause_block(run) -> None:
    _, b = run(["G0 X1", "M0"])
    assert b[-1].kind == "pause" and b[-1].mode == "M0"


@pytest.mark.parametrize("end", ["M2", "M30"])
def test_program_end_resets_modal_groups_like_grbl(end: str, run) -> None:
    it = Interpreter(wcs={"G55": (-1.0, -2.0, 0.0)})
    _, b = run(["G20 G91 G18 G55 G93 M3 S500 M8", "G0 X1", end], it)
    assert b[-1].kind == "end" and b[-1].mode == end
    s = it.state
    assert (s.motion, s.plane, s.distance, s.feed_mode, s.wcs, s.spindle, s.coolant) == \
        ("G1", "G17", "G90", "G94", "G54", "M5", "M9")
    assert s.units == "G20" and s.speed == 500  # units and S survive, as on Grbl


# ---------------------------------------------------------------- errors
@pytest.mark.parametrize("line, setup, code", [
    ("G1 X1", [], 22),                 # undefined feed
    ("G1", [], 22),
    ("G2 X1 Y1 I1", [], 22),
    ("G5 X1", [], 20),                 # unsupported G
    ("G38.2 Z-5 F100", [], 20),        # probing not supported here
    ("M6", [], 20),                    # unsupported M
    ("A5", [], 20),                    # unsupported letter
    ("G41", [], 20),
    ("G90.1", [], 20),
    ("G28.2", [], 20),
    ("G10 L3 P1 X1", [], 20),
    ("G10 L2 P1 R1 X1", [], 20),
    ("G0 G1 X1", [], 24),              # two axis commands (checked before modal group)
    ("G17 G18", [], 21),               # modal group violation
    ("M3 M5", [], 21),
    ("M7 M8", [], 21),
    ("G4 G53 P1", [], 21),
    ("G1.5 X1 F10", [], 23),           # not an integer
    ("G59.1", [], 23),
    ("M3.5", [], 23),
    ("G92 G0 X1", [], 24),
    ("G28 G92 X0", [], 24),
    ("X1 X2", [], 25),                 # repeated word
    ("F1 F2", [], 25),
    ("G10 L2 P1", [], 26),             # no axis words
    ("G92", [], 26),
    ("G2 F100", [], 26),
    ("N10000001 G0 X1", [], 27),       # line number out of range
    ("G4", [], 28),                    # missing P
    ("G10 X1", [], 28),                # missing L and P
    ("G10 L2 P7 X1", [], 29),          # P1..P6 only
    ("G53 G2 X1 Y1 I1 F10", [], 30),   # G53 needs G0/G1
    ("X1", ["G80"], 31),
    ("G2 Z1 I1 F10", [], 32),          # no axis word in plane
    ("G2 X0 Y0 R5 F10", [], 33),       # R arc to the current point
    ("G2 X10 Y0 I3 J0 F10", [], 33),   # radii differ by 4 mm
    ("G2 X0 Y0 Z5 R5 F10", [], 33),    # R arc with no travel in the plane
    ("G2 X10 Y0 R4 F10", [], 34),      # radius shorter than half the chord
    ("G2 X10 Y0 F10", [], 35),         # no IJK in plane
    ("G2 X10 Y0 K5 F10", [], 35),
    ("G0 X1 P3", [], 36),              # unused word
    ("G1 X1 R2 F10", [], 36),
    ("G2 X10 Y0 R6 I5 F10", [], 36),   # IJK unused in radius mode
    ("G43.1 X1", [], 37),
    ("T256", [], 38),
    ("F-1", [], 4), ("S-5", [], 4), ("G4 P-1", [], 4), ("N-1 G0 X1", [], 4),
])
def test_error_codes(line: str, setup: list[str], code: int, error_code) -> None:
    assert error_code(line, setup) == code


def test_error_message_is_one_line_naming_the_line() -> None:
    it = Interpreter()
    with pytest.raises(GcodeError) as info:
        it.execute("G1 X1", 17)
    msg = str(info.value)
    assert "\n" not in msg and "error:22" in msg and "line 17" in msg
    assert info.value.line == 17 and info.value.code == 22


def test_rejected_line_leaves_state_unchanged(run) -> None:
    it, _ = run(["G0 X1 Y2", "G92 X0", "M3 S100", "F300"])
    before = (it.state, it.position, dict(it.wcs), it.g92, it.g28, it.g30, it.tlo)
    for bad in ["G20 G91 G55 M8 S9 F5 G2 X1 Y1 R0.1", "G10 L20 P1 X1 Y1 G55 F2 Q1", "G17 G18 X5",
                "G92 X5 T300", "G1 X9 M7 G21 G90 G94 P1"]:
        with pytest.raises(GcodeError):
            it.execute(bad, 5)
        assert (it.state, it.position, dict(it.wcs), it.g92, it.g28, it.g30, it.tlo) == before


def test_raw_lines_are_cleaned_and_system_commands_refused(error_code) -> None:
    it = Interpreter()
    assert it.execute("g0 x1 (to one) ; done", 1)[0].end == (1, 0, 0)
    assert it.execute("", 2) == [] and it.execute("(comment)", 3) == []
    assert error_code("$H") == 3
    assert error_code("%") == 1


def test_jog_does_not_touch_modal_state(run, error_code) -> None:
    it, _ = run(["G90 G21 G1 F100"])
    blocks = it.execute("$J=G91 G20 X1 F10", 2)
    assert blocks[0].kind == "jog" and blocks[0].end == approx3((25.4, 0, 0))
    assert blocks[0].feed == pytest.approx(254.0)
    assert it.state.distance == "G90" and it.state.units == "G21" and it.state.feed == 100
    assert error_code("$J=X1") == 22
    assert error_code("$J=G1 X1 F10") == 16
    assert error_code("$J=M3 X1 F10") == 16
    assert error_code("$J=X1 F10 S5") == 36
    assert it.execute("$J=G53 X-3 F100")[0].end == (-3, 0, 0)


def test_copy_is_independent(run) -> None:
    it, _ = run(["G0 X1", "G10 L2 P1 X5"])
    other = it.copy()
    other.execute("G0 X9")
    other.execute("G10 L2 P1 X7")
    assert it.position == (1, 0, 0) and it.wcs["G54"] == (5, 0, 0)
    assert other.position == (14, 0, 0) and other.wcs["G54"] == (7, 0, 0)
