"""The simulated machine: the shared Planner in simulated time plus the executed-block bookkeeping.

``cellctl.motion.Planner`` plans and executes moves (chords for arcs); this class
remembers which program block each move belongs to, so that a block is logged
once, when its last move completes (or as ``partial`` when motion is cut short).
Positions are machine mm, feeds mm/min, times s.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from cellctl.gcode import Block
from cellctl.motion import Move, Planner, moves_from_blocks
from cellctl.profile import Kinematics

from simulators.grbl.execlog import ExecutedLog, make_record

Vec3 = tuple[float, float, float]


@dataclass
class Track:
    """One program block whose moves are (being) queued in the planner."""

    block: Block
    n_word: int          # the block's N word (0 if none): the status report's Ln field
    total: int           # moves the block was cut into
    done: int = 0


def _dist(a: Vec3, b: Vec3) -> float:
    return sum((x - y) ** 2 for x, y in zip(a, b)) ** 0.5


class Machine:
    """Planner + block tracking + executed log. Not thread-safe: the simulator thread owns it."""

    def __init__(self, kin: Kinematics, log: ExecutedLog, position: Vec3 = (0.0, 0.0, 0.0)) -> None:
        self.kin = kin
        self.log = log
        self.planner = self._new_planner(kin, position)
        self.tracks: deque[Track] = deque()

    @staticmethod
    def _new_planner(kin: Kinematics, position: Vec3) -> Planner:
        return Planner(kin, position)

    # -- queries ----------------------------------------------------------------------------
    @property
    def position(self) -> Vec3:
        return tuple(self.planner.position)  # type: ignore[return-value]

    @property
    def speed(self) -> float:
        """Current tool speed, mm/min."""
        return float(self.planner.speed)

    def free(self) -> int:
        return self.planner.free()

    def moving(self) -> bool:
        """True while any queued move is unfinished."""
        return not self.planner.is_empty()

    def line_number(self) -> int:
        """N word of the block executing now (0 when none or no N word)."""
        return self.tracks[0].n_word if self.tracks else 0

    # -- commands ----------------------------------------------------------------------------
    def moves_for(self, block: Block) -> list[Move]:
        """The planner moves (chords for arcs, per $12) of one motion block."""
        return moves_from_blocks([block], self.kin)

    def start_block(self, block: Block, n_word: int, n_moves: int) -> None:
        """Register a block before pushing its first move."""
        self.tracks.append(Track(block, n_word, n_moves))

    def push(self, move: Move) -> None:
        self.planner.push(move)

    def advance(self, dt: float) -> None:
        """Run ``dt`` simulated seconds of motion; log blocks whose last move completed."""
        for _ in self.planner.advance(dt):
            if not self.tracks:
                continue
            tr = self.tracks[0]
            tr.done += 1
            if tr.done >= tr.total:
                self.tracks.popleft()
                b = tr.block
                self.log.append(make_record(b.line, b.start, b.end, b.mode, b.feed, b.wco))

    def stop_dead(self) -> None:
        """Drop every queued move at once (reset, jog cancel, soft limit); log the block cut short."""
        pos = self.position
        if self.tracks:
            tr = self.tracks[0]
            if tr.done > 0 or _dist(pos, tr.block.start) > 1e-9:
                b = tr.block
                self.log.append(make_record(b.line, b.start, pos, b.mode, b.feed, b.wco, partial=True))
        self.tracks.clear()
        feed, rapid = self.planner.feed_override, self.planner.rapid_override
        self.planner.reset()
        self.set_overrides(feed, rapid)

    def hold(self) -> None:
        self.planner.hold()

    def resume(self) -> None:
        self.planner.resume()

    @property
    def held(self) -> bool:
        """In a hold and stopped (or nothing was moving)."""
        return bool(self.planner.held) or not self.moving()

    def set_overrides(self, feed: int, rapid: int) -> None:
        self.planner.feed_override = feed
        self.planner.rapid_override = rapid

    def rebuild(self, kin: Kinematics, position: Vec3 | None = None) -> None:
        """New limits (settings changed) or a new position (homing); only when nothing is queued."""
        pos = self.position if position is None else position
        feed, rapid = self.planner.feed_override, self.planner.rapid_override
        self.kin = kin
        self.planner = self._new_planner(kin, pos)
        self.set_overrides(feed, rapid)
