"""G-code into Modbus motion blocks, and link URLs (pure)."""

from __future__ import annotations

import math
import tomllib
from importlib import resources

import pytest

from cellctl.errors import ConfigError, GcodeError
from cellctl.gcode import Interpreter, arc_points
from cellctl.modbus_profiles import load_regmap, regmap_from_dict
from cellctl.machine.modbus_program import AUX_FLOOD, AUX_REVERSE, AUX_SPINDLE_ON, program_blocks
from drivers.modbus.url import parse_link_url

RMAP = load_regmap()
ORIGIN = (-200.0, -200.0, -10.0)


def _lines(text: str) -> list[tuple[int, str]]:
    return list(enumerate(text.strip().splitlines(), 1))


def _no_arcs():
    data = tomllib.loads(resources.files("cellctl.profiles").joinpath("modbus_default.toml").read_text())
    del data["kinds"]["arc_cw"], data["kinds"]["arc_ccw"]
    return regmap_from_dict(data, "no-arcs")


PROGRAM = """
G21 G90 G54
G0 Z5
G0 X10 Y10
M4 S12000
G1 Z-1 F200
G2 X30 Y10 I10 J0 F400
M8
G4 P0.25
G3 X10 Y10 R10
M5 M9
"""


def test_blocks_follow_the_interpreter_in_machine_coordinates() -> None:
    prog = program_blocks(_lines(PROGRAM), RMAP, Interpreter(wcs={"G54": ORIGIN}))
    kinds = [b.kind for b in prog.blocks]
    assert kinds == ["rapid", "rapid", "output", "line", "arc_cw", "output", "dwell", "arc_ccw", "output"]
    b = prog.blocks
    assert b[1].end == (-190.0, -190.0, -5.0) and b[1].line == 3
    assert b[2].aux == AUX_SPINDLE_ON | AUX_REVERSE and b[2].spindle == 12000 and b[2].line == 4
    assert (b[4].cx, b[4].cy) == (-180.0, -190.0) and b[4].end == (-170.0, -190.0, -11.0) and b[4].feed == 400
    assert b[4].spindle == 12000 and b[4].aux == AUX_SPINDLE_ON | AUX_REVERSE
    assert b[5].aux & AUX_FLOOD and b[6].dwell == pytest.approx(0.25)
    assert b[8].aux == 0 and b[8].spindle == 0
    # every motion block ends where the interpreter's block ends
    motion = [gb for gb in prog.gcode_blocks if gb.kind in ("rapid", "line", "arc")]
    assert [x.end for x in b if x.kind in ("rapid", "line", "arc_cw", "arc_ccw")] == [gb.end for gb in motion]


def test_arcs_linearised_when_the_map_has_no_arc_blocks() -> None:
    rmap = _no_arcs()
    tol = 0.01
    prog = program_blocks(_lines(PROGRAM), rmap, Interpreter(wcs={"G54": ORIGIN}), arc_tolerance=tol)
    arc = next(gb for gb in prog.gcode_blocks if gb.kind == "arc")
    chords = [b for b in prog.blocks if b.line == arc.line]
    pts = arc_points(arc, tol)
    assert len(chords) == len(pts) > 10 and all(b.kind == "line" for b in chords)
    cx, cy = arc.center[0], arc.center[1]
    prev = arc.start
    assert [b.end for b in chords] == pts
    for b in chords:   # chord ends on the circle, midpoints within the tolerance (Grbl floors the count: +10 %)
        assert math.hypot(b.x - cx, b.y - cy) == pytest.approx(10.0, abs=1e-9)
        mid = ((prev[0] + b.x) / 2, (prev[1] + b.y) / 2)
        assert 10.0 - math.hypot(mid[0] - cx, mid[1] - cy) <= 1.1 * tol
        prev = b.end


def test_bad_gcode_names_the_line() -> None:
    with pytest.raises(GcodeError, match=r"job.nc:2: .*") as info:
        program_blocks(_lines("G0 X1\nG1 X2 Q5\n"), RMAP, Interpreter(), name="job.nc")
    assert info.value.line == 2
    with pytest.raises(GcodeError, match="M0 .*not supported"):
        program_blocks(_lines("G0 X1\nM0\n"), RMAP, Interpreter())


@pytest.mark.parametrize("url,kind,where,extra", [
    ("tcp://127.0.0.1:5020", "tcp", ("127.0.0.1", 5020), {}),
    ("rtu:///dev/pts/7?baud=115200&parity=E&id=3", "rtu", "/dev/pts/7", {"baud": 115200, "parity": "E", "device_id": 3}),
    ("rtu:///tmp/cutter?timeout=0.2", "rtu", "/tmp/cutter", {"baud": 19200, "timeout": 0.2}),
])
def test_link_urls(url: str, kind: str, where: object, extra: dict) -> None:
    spec = parse_link_url(url)
    assert spec.kind == kind
    assert ((spec.host, spec.port) if kind == "tcp" else spec.path) == where
    for k, v in extra.items():
        assert getattr(spec, k) == v


@pytest.mark.parametrize("url,match", [
    ("udp://127.0.0.1:5020", "scheme must be"),
    ("rtu:///dev/pts/7?speed=9600", "unknown parameter"),
    ("rtu:///dev/pts/7?id=300", "device id"),
    ("tcp://:5020", "no host"),
    ("rtu:///dev/x?parity=X", "parity"),
])
def test_bad_link_urls(url: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_link_url(url)
