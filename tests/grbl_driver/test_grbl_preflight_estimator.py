"""Pre-flight run-time estimate over programs longer than one chunk: the streaming estimator keeps
the planner state between chunks, so the total equals one pass over the whole program (pure: no port)."""

from __future__ import annotations

import pytest

from cellctl.gcode import Interpreter
from cellctl.machine.preflight import preflight
from cellctl.motion import estimate_time, estimate_timeline
from cellctl.profile import Envelope, Kinematics
from drivers.grbl.program import clean_program

ENV = Envelope(x=(-200.0, 0.0), y=(-200.0, 0.0), z=(-50.0, 0.0))
KIN = Kinematics(max_rate=(3000.0,) * 3, acceleration=(50.0,) * 3)
WCS = {"G54": (-100.0, -100.0, -10.0)}
CHUNK = 100


def zigzag(n: int) -> list[str]:
    """``n`` short feed moves (mm) with gentle corners: the tool cruises through chunk boundaries."""
    out = ["G21G90G94", "G0X0Y0", "G1Z-1F2400"]
    for k in range(n):
        out.append(f"G1X{0.1 * (k + 1):.1f}Y{0.01 * (k % 2):.2f}")
    return out + ["G0Z5"]


def blocks_of(prog: list[str]):
    it = Interpreter(wcs=WCS)
    return [b for n, t in enumerate(prog, 1) for b in it.execute(t, n)]


def test_estimate_over_many_chunks_equals_one_pass_over_the_program() -> None:
    prog = zigzag(7 * CHUNK + 37)
    rep = preflight(clean_program(prog), ENV, KIN, wcs=WCS, chunk=CHUNK)
    blocks = blocks_of(prog)
    whole = estimate_time(blocks, KIN)
    assert rep.ok and rep.lines_total == len(prog)
    assert rep.estimate_s == pytest.approx(whole, rel=1e-12)
    # estimating each chunk from rest (what pre-flight used to do) is measurably slower
    chunked = sum(estimate_time(blocks[i:i + CHUNK], KIN) for i in range(0, len(blocks), CHUNK))
    assert chunked > whole + 1.0


def test_time_marks_sit_between_the_line_and_the_next_on_the_whole_program_timeline() -> None:
    prog = zigzag(5 * CHUNK)
    rep = preflight(clean_program(prog), ENV, KIN, wcs=WCS, chunk=CHUNK)
    blocks = blocks_of(prog)
    timeline = estimate_timeline(blocks, KIN)       # one move per block here (no arcs)
    assert len(timeline) == len(blocks)
    done_at = {b.line: t for b, t in zip(blocks, timeline)}
    assert len(rep.time_marks) >= 5
    assert rep.time_marks[-1] == (len(prog), rep.estimate_s)
    lines = [m[0] for m in rep.time_marks]
    times = [m[1] for m in rep.time_marks]
    assert lines == sorted(set(lines)) and times == sorted(times)
    for line, t in rep.time_marks[:-1]:
        assert done_at[line] == pytest.approx(t, rel=1e-9) or done_at[line] < t < done_at[line + 1], (line, t)


def test_resumed_preflight_continues_from_the_given_interpreter() -> None:
    prog = zigzag(3 * CHUNK)
    it = Interpreter(wcs=WCS)
    for n, t in enumerate(prog[:CHUNK], 1):
        it.execute(t, n)
    rest = [pl for pl in clean_program(prog) if pl.source > CHUNK]
    rep = preflight(rest, ENV, KIN, wcs=WCS, chunk=CHUNK, interpreter=it.copy())
    tail = [b for n, t in enumerate(prog, 1) if n > CHUNK for b in it.execute(t, n)]
    assert rep.estimate_s == pytest.approx(estimate_time(tail, KIN), rel=1e-12)
