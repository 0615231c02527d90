"""Integration helpers: the GRBL simulator on a real pty, a MachineController on the same port,
and ground truth from cellctl.gcode (what each program line must make the machine do)."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from cellctl.gcode import Interpreter
from cellctl.machine import JOB_ENDED, Job, MachineController, MachineSnapshot
from cellctl.machine.grbl import GrblMachine
from drivers.grbl.program import clean_program
from simulators.grbl.testing import running_simulator

ROOT = Path(__file__).resolve().parents[2]
#: the installed console script's code path (cellctl.cli:main), run with this interpreter
CELLCTL = [sys.executable, "-m", "cellctl.cli"]

#: fast machine: the simulator's motion runs in seconds at a high time scale
FAST = {110: 20000.0, 111: 20000.0, 112: 20000.0, 120: 3000.0, 121: 3000.0, 122: 3000.0}
JOB_TIMEOUT = 120.0


def zigzag(n: int, feed: float = 6000.0, step: float = 0.5) -> list[str]:
    """``n`` program lines, every G1 to a distinct point (machine space is negative: G54 moves it)."""
    lines = ["G21G90G94", "G10L2P1X-190Y-190Z-10", "G0Z1", "G0X0Y0", f"G1Z-1F{feed:.0f}"]
    cols = 60
    i = 0
    while len(lines) < n:
        row, col = divmod(i, cols)
        x = (col if row % 2 == 0 else cols - 1 - col) * step
        lines.append(f"G1X{x:.3f}Y{row * step + (i % 3) * 0.01:.3f}")
        i += 1
    return lines


def digits_program(n: int) -> list[str]:
    """Lines in which any dropped or garbled byte makes the line invalid (or leaves its value unchanged)."""
    lines = ["G21G90G94", "G10L2P1X-100Y-100Z-10", "G1Z-1.F3000."]
    i = 0
    while len(lines) < n:
        lines.append(f"G1X{i % 10}.Y{(i // 10) % 10}.")
        i += 1
    return lines


def expected_blocks(lines: list[str]) -> list[tuple[int, tuple[float, ...]]]:
    """(line, end machine mm rounded) of every motion block the program must execute, in order."""
    it = Interpreter()
    out = []
    for n, text in enumerate(lines, 1):
        if text.startswith("$") and not text.startswith("$J="):
            continue      # a system command: no motion
        for b in it.execute(text, n):
            if b.is_motion:
                out.append((n, tuple(round(v, 3) for v in b.end)))
    return out


def executed_blocks(records: list[dict[str, Any]]) -> list[tuple[int, tuple[float, ...]]]:
    return [(r["line"], tuple(round(v, 3) for v in r["end"])) for r in records if r["mode"] != "G4"]


def assert_prefix_once(executed: list, expected: list, partial_last: bool = False) -> int:
    """The executed blocks are exactly the first k expected blocks, in order (none twice); returns k.

    ``partial_last``: the last record may be a block cut short by a stop (same line, other end).
    """
    k = len(executed)
    if partial_last and k and executed[-1] != expected[k - 1]:
        assert executed[-1][0] == expected[k - 1][0], "last executed block is not the next program line"
        assert executed[:-1] == expected[:k - 1], "executed log is not a prefix of the program"
        return k - 1
    assert executed == expected[:k], "executed log is not a prefix of the program"
    return k


def assert_prefix_skipping(executed: list, expected: list, bad_line: int, max_gap: int = 2) -> None:
    """Executed = expected with the corrupted line(s) at ``bad_line`` left out, a prefix, each once, in order.

    Lines already in the controller's RX buffer behind a rejected line may still run (Grbl parses
    them before the feed hold lands); when a newline was lost two lines merged into one rejected
    line and the controller numbers later lines one lower, so after the gap only ends are compared.
    The last record may be cut short by the stop.
    """
    i = 0
    while i < len(executed) and i < len(expected) and executed[i] == expected[i]:
        i += 1
    assert all(line < bad_line for line, _ in executed[:i])
    if i == len(executed):
        return
    if i == len(executed) - 1 and i < len(expected) and executed[i][0] == expected[i][0] < bad_line:
        return      # stopped inside the next line before reaching the bad one
    tail = [end for _, end in executed[i:]]
    for gap in range(1, max_gap + 1):
        skipped = [line for line, _ in expected[i:i + gap]]
        rest = [end for _, end in expected[i + gap:]]
        if bad_line in skipped and (tail[:-1] == rest[:len(tail) - 1]) and len(tail) <= len(rest):
            return
    raise AssertionError(f"executed log after line {bad_line} is not the program without the bad line: "
                         f"{executed[i:i + 3]} vs {expected[i:i + 4]}")


@pytest.fixture
def sim_factory(tmp_path: Path) -> Iterator[Any]:
    stack = contextlib.ExitStack()

    def make(**cfg: Any):
        cfg.setdefault("time_scale", 20.0)
        cfg.setdefault("settings", dict(FAST))
        cfg.setdefault("executed_log", str(tmp_path / "executed.jsonl"))
        return stack.enter_context(running_simulator(**cfg))
    with stack:
        yield make


@contextlib.contextmanager
def controller(port: str, **kw: Any) -> Iterator[MachineController]:
    kw.setdefault("status_timeout", 5.0)
    ctl = MachineController(GrblMachine(port, **kw))
    ctl.open()
    try:
        yield ctl
    finally:
        ctl.close()


def run_job(ctl: MachineController, lines: list[str], check: bool = False, timeout: float = JOB_TIMEOUT,
            observer: Any = None) -> MachineSnapshot:
    job = Job(lines=clean_program(lines), total=len(lines), check=check, observer=observer)
    ctl.start(job).result(30)
    return ctl.wait(lambda s: s.job in JOB_ENDED, timeout)


def cellctl_stream(*args: str, timeout: float = 180.0, **kw: Any) -> subprocess.CompletedProcess:
    """Run the real ``cellctl stream`` command in a subprocess."""
    return subprocess.run(CELLCTL + ["stream", *args], capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)), cwd=ROOT, **kw)
