"""Run-time estimates from the planner simulation (acceleration and look-ahead included).

The same :class:`~cellctl.motion.planner.Planner` as the simulators, fed by an ideal feeder that
refills the buffer the moment a block completes, so the estimate equals the run time of a
well-fed stream. Dwells count; the operator's wait at M0 does not.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from cellctl.gcode import Block, Interpreter, clean_line
from cellctl.motion.moves import Move, moves_from_blocks
from cellctl.motion.planner import Planner
from cellctl.profile import Kinematics

Vec3 = tuple[float, float, float]


def _as_moves(items: Iterable[Move | Block], kin: Kinematics) -> list[Move]:
    moves: list[Move] = []
    pending: list[Block] = []
    for it in items:
        if isinstance(it, Move):
            if pending:
                moves += moves_from_blocks(pending, kin)
                pending = []
            moves.append(it)
        else:
            pending.append(it)
    if pending:
        moves += moves_from_blocks(pending, kin)
    return moves


def estimate_time(moves_or_blocks: Iterable[Move | Block], kin: Kinematics) -> float:
    """Seconds to execute the moves (or interpreted blocks) on a Grbl-like planner, always fed."""
    return estimate_timeline(moves_or_blocks, kin)[-1] if moves_or_blocks else 0.0


def estimate_timeline(moves_or_blocks: Iterable[Move | Block], kin: Kinematics) -> list[float]:
    """Cumulative completion time (s) of each move, in order; the last entry is the total.

    Returns ``[0.0]`` for no moves. Blocks are converted with :func:`moves_from_blocks` first, so an
    arc contributes one entry per chord.
    """
    moves = _as_moves(moves_or_blocks, kin)
    if not moves:
        return [0.0]
    planner = Planner(kin, moves[0].start)
    times: list[float] = []
    total = 0.0
    i = 0
    n = len(moves)
    while True:
        while i < n and planner.free() > 0:
            planner.push(moves[i])
            i += 1
        dt, done = planner.run_head()
        total += dt
        times.extend(total for _ in done)
        if i >= n and planner.is_empty():
            times.extend(total for _ in planner.advance(0.0))
            break
    return times


class Estimator:
    """Streaming form of :func:`estimate_time` for programs too long to hold in memory.

    ``add`` moves or blocks in any number of chunks; the planner state carries over between chunks,
    so the total equals ``estimate_time`` over the whole program. ``elapsed`` is the time (s) of
    the moves already completed; ``finish()`` drains the buffer and returns the total.
    """

    def __init__(self, kin: Kinematics, position: Vec3 | None = None) -> None:
        self.kin = kin
        self.elapsed = 0.0
        self.moves = 0
        self._planner: Planner | None = None if position is None else Planner(kin, position)

    def add(self, moves_or_blocks: Iterable[Move | Block]) -> None:
        """Queue more moves (or interpreted blocks), running the planner whenever its buffer is full."""
        for m in _as_moves(moves_or_blocks, self.kin):
            p = self._planner
            if p is None:
                p = self._planner = Planner(self.kin, m.start)
            while p.free() <= 0:
                self.elapsed += p.run_head()[0]
            p.push(m)
            self.moves += 1

    def finish(self) -> float:
        """Run everything still buffered; the total time in seconds."""
        p = self._planner
        while p is not None and not p.is_empty():
            self.elapsed += p.run_head()[0]
        return self.elapsed


def program_blocks(lines: Iterable[str], position: Vec3 = (0.0, 0.0, 0.0),
                   wcs: dict[str, tuple[float, float, float]] | None = None) -> list[Block]:
    """Interpret G-code text lines (1-based line numbers) into blocks; GcodeError names the line."""
    it = Interpreter(position, wcs)
    out: list[Block] = []
    for n, raw in enumerate(lines, 1):
        line = clean_line(raw)
        if line:
            out += it.execute(line, n)
    return out


def estimate_program(lines: Sequence[str] | Iterable[str], kin: Kinematics,
                     position: Vec3 = (0.0, 0.0, 0.0),
                     wcs: dict[str, tuple[float, float, float]] | None = None) -> float:
    """Seconds to run a G-code program (text lines) from ``position`` (machine mm)."""
    return estimate_time(program_blocks(lines, position, wcs), kin)


__all__ = ["estimate_time", "estimate_timeline", "estimate_program", "program_blocks", "Estimator"]
