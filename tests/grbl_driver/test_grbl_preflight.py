"""Pre-flight: envelope lines, line-rate warnings, time estimate (pure: no port)."""

from __future__ import annotations

from cellctl.machine.preflight import preflight
from cellctl.motion import estimate_time
from cellctl.gcode import Interpreter
from cellctl.profile import Envelope, Kinematics
from drivers.grbl.program import clean_program

ENV = Envelope(x=(-200.0, 0.0), y=(-200.0, 0.0), z=(-50.0, 0.0))
KIN = Kinematics(max_rate=(3000.0,) * 3, acceleration=(200.0,) * 3)
WCS = {"G54": (-100.0, -100.0, -10.0)}


def test_envelope_violations_list_their_lines_including_arcs() -> None:
    prog = ["G21G90", "G0X0Y0", "G1X50Y0F500", "G1X101Y0", "G0X0Y0", "G2X0Y0I0J95", "G1Z20"]
    rep = preflight(clean_program(prog), ENV, KIN, wcs=WCS, estimate=False)
    assert not rep.ok
    assert [i.line for i in rep.envelope] == [4, 6, 7]   # machine X +1; the circle reaches machine Y +90; Z +10
    assert "X" in rep.envelope[0].text and "Z" in rep.envelope[2].text
    assert "4" in rep.envelope_message("p.nc")


def test_inside_envelope_is_ok_and_estimate_matches_the_motion_model() -> None:
    prog = ["G21G90", "G1X10Y10F1200", "G1X20Y5", "G2X30Y5R5", "G0X0Y0"]
    rep = preflight(clean_program(prog), ENV, KIN, wcs=WCS)
    assert rep.ok and rep.envelope_count == 0 and rep.lines_total == 5
    it = Interpreter(wcs=WCS)
    blocks = [b for n, t in enumerate(prog, 1) for b in it.execute(t, n)]
    assert rep.estimate_s is not None and abs(rep.estimate_s - estimate_time(blocks, KIN)) < 1e-9
    assert rep.time_marks[-1] == (5, rep.estimate_s)


def test_line_rate_warning_names_dense_moves() -> None:
    prog = ["G21G91", "G1X1F3000"] + ["X0.05"] * 20 + ["X5"]   # 3000/60/0.05 = 1000 lines/s
    rep = preflight(clean_program(prog), ENV, KIN, wcs={"G54": (-150.0, -100.0, -10.0)}, estimate=False)
    assert rep.rate_count == 20 and rep.rate_lines[0] == 3 and round(rep.worst_rate) == 1000
    w = rep.warnings()
    assert w and "1000 lines/s" in w[0] and "3-22" in w[0]


def test_gcode_errors_are_reported_not_fatal() -> None:
    rep = preflight(clean_program(["G21", "G1X1", "G5", "G1X2F100"]), ENV, KIN, wcs=WCS, estimate=False)
    assert rep.gcode_error_count == 2 and [i.line for i in rep.gcode_errors] == [2, 3]
    assert rep.ok
