"""Fixtures for the Modbus tests: simulators on loopback TCP and on pty pairs, programs, ground truth."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from cellctl.gcode import Interpreter
from cellctl.modbus_profiles import MotionBlock, RegisterMap, load_regmap, quantize
from cellctl.profile import load_profile
from cellctl.machine.modbus_program import ModbusProgram, program_blocks
from simulators.modbus.server import ModbusCutterSimulator, SimConfig

MODES = {"rapid": "G0", "line": "G1", "arc_cw": "G2", "arc_ccw": "G3", "dwell": "G4"}

# A small cutting job in work coordinates (G54 = the machine profile's work origin -200,-200,-10):
# rapids, plunges, lines, both arc directions, a dwell, spindle and coolant changes.
PROGRAM = """\
G21 G90 G94 G54
G0 Z5
G0 X10 Y10
M3 S10000
G1 Z-1 F300
G1 X60 F1200
G2 X80 Y30 I0 J20
G1 Y60
G3 X60 Y80 I-20 J0
G1 X10
G1 Y10
G4 P0.2
G0 Z5
M8
G0 X100 Y100
G1 Z-1 F300
G2 X100 Y100 I15 J0 F1500
G0 Z5
M5 M9
G0 X0 Y0
"""


def program_lines(text: str = PROGRAM) -> list[tuple[int, str]]:
    return [(n, t) for n, t in enumerate(text.splitlines(), 1) if t.strip()]


def make_program(text: str = PROGRAM, rmap: RegisterMap | None = None) -> ModbusProgram:
    """The program as blocks, from the controller's power-up position (0, 0, 0)."""
    machine = load_profile()
    return program_blocks(program_lines(text), rmap or load_regmap(),
                          Interpreter(position=(0.0, 0.0, 0.0), wcs={"G54": machine.work_origin}),
                          machine.kinematics.arc_tolerance)


def expected_records(blocks: list[MotionBlock], rmap: RegisterMap | None = None) -> list[tuple]:
    """(line, mode, end rounded to 0.001 mm) of every block the cutter logs, in order."""
    rm = rmap or load_regmap()
    out = []
    for b in blocks:
        if b.kind in MODES:
            q = quantize(b, rm)
            out.append((b.line, MODES[b.kind], tuple(round(v, 3) for v in q.end)))
    return out


def truth(text: str = PROGRAM, start: tuple[float, float, float] = (0.0, 0.0, 0.0),
          work_origin: tuple[float, float, float] | None = None) -> list[tuple[int, str, tuple[float, float, float]]]:
    """(line, G code, machine end mm) of every block the cutter must log (motion and dwells), from
    :class:`cellctl.gcode.Interpreter` over the G-code text -- not from the Modbus driver's translation.
    G54 = ``work_origin`` (default: the default machine profile's)."""
    origin = work_origin if work_origin is not None else load_profile().work_origin
    interp = Interpreter(position=start, wcs={"G54": origin})
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        for b in interp.execute(line, n):
            if b.kind in ("rapid", "line", "arc", "dwell"):
                out.append((b.line, b.mode, b.end))
    return out


def assert_log_matches(records: list[dict], expected: list[tuple], continuous: bool = True) -> None:
    """The cutter's executed log is ``expected`` (from :func:`truth`): same lines and G codes in order,
    ends within 0.002 mm (its registers hold integer micrometres), and (``continuous``) each block
    starting where the previous one ended -- not so where a stop cut a block short."""
    assert [(r["line"], r["mode"]) for r in records] == [(n, m) for n, m, _ in expected]
    for r, (_, _, end) in zip(records, expected):
        assert r["end"] == pytest.approx(end, abs=0.002), r
    if continuous:
        assert_continuous(records)


def logged_records(records: list[dict]) -> list[tuple]:
    return [(r["line"], r["mode"], tuple(round(v, 3) for v in r["end"])) for r in records]


def assert_continuous(records: list[dict]) -> None:
    """Each executed block starts where the previous one ended (no block skipped or doubled)."""
    for a, b in zip(records, records[1:]):
        assert b["start"] == pytest.approx(a["end"], abs=1e-9), (a, b)


def wait_until(pred: Callable[[], Any], timeout: float, what: str, step: float = 0.01) -> Any:
    deadline = time.monotonic() + timeout
    while True:
        value = pred()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(step)


@pytest.fixture
def modbus_sim(tmp_path) -> Iterator[Callable[..., ModbusCutterSimulator]]:
    """Factory: ``modbus_sim(mode="tcp"|"rtu", **SimConfig fields)`` -> a started simulator."""
    started: list[ModbusCutterSimulator] = []

    def make(mode: str = "tcp", **kw: Any) -> ModbusCutterSimulator:
        kw.setdefault("time_scale", 50.0)
        if mode == "tcp":
            cfg = SimConfig(tcp=("127.0.0.1", 0), **kw)
        else:
            kw.setdefault("baud", 115200)
            cfg = SimConfig(rtu=str(tmp_path / f"rtu{len(started)}"), **kw)
        sim = ModbusCutterSimulator(cfg)
        sim.start()
        started.append(sim)
        return sim

    yield make
    for sim in started:
        with contextlib.suppress(Exception):
            sim.stop()


VFD_PROGRAM = """G21 G91
G1 X-4 F1200
M3 S12000
G1 X-4
G1 Y-4
S6000
G1 Y-4
M5
G1 X4
"""


def vfd_move_at(x: float, y: float) -> str:
    """Which move of VFD_PROGRAM the tool is in the middle of (machine mm), or "stopped" at a corner."""
    if y == 0 and -8 < x < -4:
        return "after M3 a"
    if x == -8 and -4 < y < 0:
        return "after M3 b"
    if x == -8 and -8 < y < -4:
        return "after S6000"
    if y == -8 and -8 < x < -4:
        return "after M5"
    return "first" if y == 0 and -4 < x < 0 else "stopped"


@contextlib.contextmanager
def sample_vfd(grbl: Any, vfd_sim: Any, period: float = 0.005) -> Iterator[list[tuple[str, float]]]:
    """While the block runs, sample (which VFD_PROGRAM move is under way, VFD rpm) every ``period`` s."""
    samples: list[tuple[str, float]] = []
    stop = threading.Event()

    def sample() -> None:
        while not stop.is_set():
            x, y, _ = grbl.snapshot().get("mpos", (0.0, 0.0, 0.0))
            samples.append((vfd_move_at(x, y), vfd_sim.vfd.rpm))
            time.sleep(period)

    t = threading.Thread(target=sample, daemon=True)
    t.start()
    try:
        yield samples
    finally:
        stop.set()
        t.join(2)


def assert_spindle_gated(samples: list[tuple[str, float]]) -> None:
    """The moves after M3 ran only at 12,000 rpm, after S6000 at 6,000, after M5 stopped; and the
    stream was seen waiting while the spindle ramped."""
    for move, rpm in samples:
        if move in ("after M3 a", "after M3 b"):
            assert rpm == pytest.approx(12000, rel=0.021), (move, rpm)
        elif move == "after S6000":
            assert rpm == pytest.approx(6000, rel=0.021), (move, rpm)
        elif move == "after M5":
            assert abs(rpm) <= 30, (move, rpm)
    assert {m for m, _ in samples} >= {"after M3 a", "after M3 b", "after S6000", "after M5"}
    assert [rpm for move, rpm in samples if move == "stopped" and 100 < rpm < 11000], \
        "the stream never waited while the spindle ramped"


class Kit:
    """The helpers above, handed to tests as the ``mbkit`` fixture (test modules cannot import conftest)."""

    PROGRAM = PROGRAM
    VFD_PROGRAM = VFD_PROGRAM
    vfd_move_at = staticmethod(vfd_move_at)
    sample_vfd = staticmethod(sample_vfd)
    assert_spindle_gated = staticmethod(assert_spindle_gated)
    program_lines = staticmethod(program_lines)
    truth = staticmethod(truth)
    assert_log_matches = staticmethod(assert_log_matches)
    make_program = staticmethod(make_program)
    expected_records = staticmethod(expected_records)
    logged_records = staticmethod(logged_records)
    assert_continuous = staticmethod(assert_continuous)
    wait_until = staticmethod(wait_until)


@pytest.fixture
def mbkit() -> type[Kit]:
    return Kit
