"""Moves: the planner's unit of work, and the conversion from interpreted G-code blocks.

Coordinates are machine mm, feeds mm/min, dwell s. Arcs become chords as Grbl's ``mc_arc`` cuts
them (``kin.arc_tolerance`` is ``$12``); rapids get the axis-limited maximum rate of their
direction, as Grbl's planner gives them (``limit_value_by_axis_maximum`` over ``$110-$112``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from cellctl.gcode import Block, arc_points
from cellctl.profile import Kinematics

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Move:
    """One straight motion (or a dwell/synchronisation point) for the planner.

    ``feed`` is the requested rate in mm/min (rapids: the axis-limited max rate). A dwell is a Move
    with ``start == end`` and ``dwell > 0``; ``sync`` marks any point where Grbl drains its planner
    before going on (G4 including ``G4 P0``, M0, M2, M30): the tool stops there.
    ``block`` is the interpreted block the move came from (None for hand-made moves) and ``last``
    is true on its final chord, so a simulator can log one record per executed block.
    """

    start: Vec3
    end: Vec3
    feed: float
    rapid: bool = False
    line: int = 0
    dwell: float = 0.0
    sync: bool = False
    block: Block | None = field(default=None, compare=False, repr=False)
    last: bool = True

    @property
    def length(self) -> float:
        """Straight-line length, mm."""
        return math.dist(self.start, self.end)

    @property
    def is_barrier(self) -> bool:
        """True for a dwell or sync point: the planner comes to a stop before it."""
        return self.dwell > 0.0 or self.sync


def limit_by_axis(limits: Sequence[float], unit: Sequence[float]) -> float:
    """Grbl's ``limit_value_by_axis_maximum``: the largest value along ``unit`` with no axis over its limit."""
    best = math.inf
    for lim, u in zip(limits, unit):
        if u:
            v = lim / (u if u > 0.0 else -u)
            if v < best:
                best = v
    return best


def rapid_rate(start: Sequence[float], end: Sequence[float], kin: Kinematics) -> float:
    """Rapid rate (mm/min) along start->end, limited per axis by ``kin.max_rate``."""
    d = [e - s for s, e in zip(start, end)]
    length = math.sqrt(sum(x * x for x in d))
    if length == 0.0:
        return float(max(kin.max_rate))
    return limit_by_axis(kin.max_rate, [x / length for x in d])


def moves_from_blocks(blocks: Iterable[Block], kin: Kinematics) -> list[Move]:
    """Convert interpreted blocks to planner moves: arcs into Grbl chords, dwells and stops into sync points.

    ``pause`` (M0) and ``end`` (M2/M30) become zero-time sync moves (Grbl drains its buffer there;
    the operator's wait after M0 is not modelled).
    """
    out: list[Move] = []
    for b in blocks:
        if b.kind == "rapid":
            out.append(Move(b.start, b.end, rapid_rate(b.start, b.end, kin), True, b.line, block=b))
        elif b.kind in ("line", "jog"):
            out.append(Move(b.start, b.end, b.feed, False, b.line, block=b))
        elif b.kind == "arc":
            prev = b.start
            pts = arc_points(b, kin.arc_tolerance)
            for k, p in enumerate(pts, 1):
                out.append(Move(prev, p, b.feed, False, b.line, block=b, last=k == len(pts)))
                prev = p
        elif b.kind in ("dwell", "pause", "end"):
            out.append(Move(b.start, b.start, 0.0, False, b.line, dwell=b.dwell, sync=True, block=b))
    return out


__all__ = ["Move", "moves_from_blocks", "limit_by_axis", "rapid_rate"]
