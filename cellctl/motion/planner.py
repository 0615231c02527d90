"""An incremental Grbl 1.1h-like motion planner and executor running in simulated time.

Modelled on Grbl's ``planner.c`` (junction speeds from the junction deviation ``$11`` and a
centripetal acceleration, per-axis rate/acceleration limits projected on each block, a reverse and
a forward pass over the buffered blocks with the last one planned to stop, the "planned pointer"
that skips blocks that can no longer improve) and ``stepper.c`` (each block executed as
accelerate / cruise / decelerate from the speed it actually has, feed hold as a forced
deceleration, overrides re-planning the buffer). Speeds inside are mm/s, lengths mm, times s;
the public ``speed`` and ``Move.feed`` are mm/min.

Cost: ``push`` re-plans O(buffer) (usually far less, thanks to the planned pointer);
``advance(dt)`` is O(1) plus O(1) per phase or block it finishes.
"""

from __future__ import annotations

import math
from collections import deque

from cellctl.errors import CellError, ConfigError
from cellctl.motion.moves import Move, limit_by_axis
from cellctl.motion.profile import Phase, block_phases, hold_phases, phase_time
from cellctl.profile import Kinematics

Vec3 = tuple[float, float, float]

MINIMUM_FEED_RATE = 1.0 / 60.0    # mm/s (Grbl: 1 mm/min)
MINIMUM_JUNCTION_SPEED = 0.0      # mm/s
SOME_LARGE_VALUE = 1.0e38
FEED_OVERRIDE_RANGE = (10, 200)   # %
RAPID_OVERRIDES = (25, 50, 100)   # %


class _Block:
    """One buffered planner block (Grbl ``plan_block_t``), speeds squared in (mm/s)^2."""

    __slots__ = ("move", "length", "remaining", "unit", "accel", "rapid_rate", "programmed", "barrier",
                 "dwell_left", "max_junction_sqr", "max_entry_sqr", "entry_sqr", "riders")

    def __init__(self, move: Move, kin: Kinematics) -> None:
        self.move = move
        self.riders: list[Move] = []
        self.barrier = move.is_barrier
        self.dwell_left = move.dwell
        d = [e - s for s, e in zip(move.start, move.end)]
        length = 0.0 if self.barrier else math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        self.length = self.remaining = length
        if length > 0.0:
            self.unit: Vec3 = (d[0] / length, d[1] / length, d[2] / length)
            self.accel = limit_by_axis(kin.acceleration, self.unit)
            self.rapid_rate = limit_by_axis(kin.max_rate, self.unit) / 60.0
        else:
            self.unit = (0.0, 0.0, 0.0)
            self.accel = float(min(kin.acceleration))
            self.rapid_rate = 0.0
        self.programmed = move.feed / 60.0
        self.max_junction_sqr = 0.0
        self.max_entry_sqr = 0.0
        self.entry_sqr = 0.0


class Planner:
    """Grbl-like look-ahead planner plus executor in simulated time.

    ``push`` moves while ``free() > 0``; ``advance(dt)`` runs ``dt`` seconds and returns the moves
    completed. ``hold()`` decelerates to a stop (``held`` once stopped), ``resume()`` goes on from
    there (ignored until the hold has stopped, as on Grbl); ``reset()`` stops dead and drops the
    buffer. Zero-length moves are not planned (Grbl drops them) but are still reported, in order,
    as completed.
    """

    def __init__(self, kin: Kinematics, position: Vec3 = (0.0, 0.0, 0.0)) -> None:
        if kin.planner_blocks < 1:
            raise ConfigError(f"planner_blocks must be at least 1, got {kin.planner_blocks}")
        self.kin = kin
        self.capacity: int = kin.planner_blocks
        self._blocks: deque[_Block] = deque()
        self._planned = 0
        self._prev_unit: Vec3 | None = None
        self._prev_nominal = 0.0
        self._feed_ovr = 100
        self._rapid_ovr = 100
        self.holding = False
        self.held = False
        self.starvations = 0
        self._dry = False
        self.time = 0.0
        self._rest: Vec3 = (float(position[0]), float(position[1]), float(position[2]))
        self._pending: list[Move] = []
        # execution state of the head block
        self._phases: list[Phase] = []
        self._durs: list[float] = []
        self._pi = 0
        self._pt = 0.0
        self._ps0 = 0.0       # distance into the block where the current phase starts, mm
        self._stops_mid = False
        self._dirty = False   # head profile not yet computed from _v_start
        self._v_start = 0.0

    # ------------------------------------------------------------------ queries
    def free(self) -> int:
        """Free planner slots."""
        return self.capacity - len(self._blocks)

    def is_empty(self) -> bool:
        """True when no block is buffered or executing."""
        return not self._blocks

    @property
    def current(self) -> Move | None:
        """The move being executed (or dwelt on), or None."""
        return self._blocks[0].move if self._blocks else None

    def _state(self) -> tuple[float, float]:
        """(distance travelled since the head's profile was computed mm, speed mm/s)."""
        if self._dirty:
            return 0.0, self._v_start
        if self._pi >= len(self._phases):
            v = self._phases[-1][1] if self._phases else 0.0
            return self._ps0, v
        v0, v1, _ = self._phases[self._pi]
        dur = self._durs[self._pi]
        t = self._pt
        a = (v1 - v0) / dur if dur > 0 else 0.0
        return self._ps0 + v0 * t + 0.5 * a * t * t, v0 + a * t

    @property
    def speed(self) -> float:
        """Current tool speed, mm/min."""
        if not self._blocks or self.held or self._blocks[0].barrier:
            return 0.0
        return self._state()[1] * 60.0

    @property
    def position(self) -> Vec3:
        """Current tool position, machine mm."""
        if not self._blocks:
            return self._rest
        b = self._blocks[0]
        if b.barrier:
            return b.move.start
        s = min(self._state()[0] + (b.length - b.remaining), b.length)
        st = b.move.start
        u = b.unit
        return (st[0] + u[0] * s, st[1] + u[1] * s, st[2] + u[2] * s)

    @property
    def dwelling(self) -> bool:
        """True while the head of the buffer is a dwell or sync point."""
        return bool(self._blocks) and self._blocks[0].barrier

    def plan(self) -> list[tuple[Move, float, float]]:
        """The buffered plan: ``(move, entry speed, nominal speed)`` per block, mm/min (diagnostics)."""
        return [(b.move, math.sqrt(b.entry_sqr) * 60.0, self._nominal(b) * 60.0) for b in self._blocks]

    # ------------------------------------------------------------------ overrides
    @property
    def feed_override(self) -> int:
        """Feed override, % (10..200)."""
        return self._feed_ovr

    @feed_override.setter
    def feed_override(self, value: int) -> None:
        lo, hi = FEED_OVERRIDE_RANGE
        value = int(min(max(value, lo), hi))
        if value != self._feed_ovr:
            self._feed_ovr = value
            self._update_profiles()

    @property
    def rapid_override(self) -> int:
        """Rapid override, % (25, 50 or 100)."""
        return self._rapid_ovr

    @rapid_override.setter
    def rapid_override(self, value: int) -> None:
        if value not in RAPID_OVERRIDES:
            raise ConfigError(f"rapid override must be one of 25, 50, 100 %, got {value}")
        if value != self._rapid_ovr:
            self._rapid_ovr = value
            self._update_profiles()

    def _nominal(self, b: _Block) -> float:
        """Grbl ``plan_compute_profile_nominal_speed``, mm/s."""
        if b.barrier:
            return 0.0
        if b.move.rapid:
            v = b.rapid_rate * 0.01 * self._rapid_ovr
        else:
            v = min(b.programmed * 0.01 * self._feed_ovr, b.rapid_rate)
        return v if v > MINIMUM_FEED_RATE else MINIMUM_FEED_RATE

    def _update_profiles(self) -> None:
        """Grbl ``plan_update_velocity_profile_parameters`` + ``plan_cycle_reinitialize``."""
        prev = SOME_LARGE_VALUE
        for b in self._blocks:
            nom = self._nominal(b)
            b.max_entry_sqr = min(min(nom, prev) ** 2, b.max_junction_sqr)
            prev = nom
        self._prev_nominal = prev if self._blocks else self._prev_nominal
        self._replan(reset_planned=True)

    # ------------------------------------------------------------------ feeding
    def push(self, move: Move) -> None:
        """Append a move (only when ``free() > 0``) and re-plan the buffer."""
        if self.free() <= 0:
            raise CellError(f"planner buffer full ({self.capacity} blocks): push only when free() > 0")
        zero = not move.is_barrier and move.start == move.end
        if zero:
            if self._blocks:
                self._blocks[-1].riders.append(move)
            else:
                self._pending.append(move)
            return
        b = _Block(move, self.kin)
        if b.length == 0.0 and not b.barrier:  # below float resolution: treat as zero length
            (self._blocks[-1].riders if self._blocks else self._pending).append(move)
            return
        if not b.barrier and self._dry:
            self.starvations += 1
        self._dry = False
        if b.barrier:
            self._prev_unit = None
            self._prev_nominal = 0.0
        else:
            if self._blocks and self._prev_unit is not None:
                b.max_junction_sqr = self._junction_sqr(self._prev_unit, b.unit)
            nom = self._nominal(b)
            b.max_entry_sqr = min(min(nom, self._prev_nominal) ** 2, b.max_junction_sqr)
            self._prev_nominal = nom
            self._prev_unit = b.unit
        if not self._blocks:
            self._blocks.append(b)
            self._planned = 0
            self._load_head(0.0)
            return
        self._blocks.append(b)
        self._replan(reset_planned=False)

    def _junction_sqr(self, prev: Vec3, unit: Vec3) -> float:
        """Max junction speed squared, (mm/s)^2, from the junction deviation (Grbl planner.c)."""
        cos_theta = -(prev[0] * unit[0] + prev[1] * unit[1] + prev[2] * unit[2])
        if cos_theta > 0.999999:
            return MINIMUM_JUNCTION_SPEED ** 2
        if cos_theta < -0.999999:
            return SOME_LARGE_VALUE
        j = (unit[0] - prev[0], unit[1] - prev[1], unit[2] - prev[2])
        n = math.sqrt(j[0] * j[0] + j[1] * j[1] + j[2] * j[2])
        acc = limit_by_axis(self.kin.acceleration, (j[0] / n, j[1] / n, j[2] / n))
        sin_half = math.sqrt(0.5 * (1.0 - cos_theta))
        return max(MINIMUM_JUNCTION_SPEED ** 2,
                   acc * self.kin.junction_deviation * sin_half / (1.0 - sin_half))

    def _replan(self, reset_planned: bool) -> None:
        """Sync the head block's entry to the actual speed, recalculate, and re-profile the head."""
        if not self._blocks:
            return
        head = self._blocks[0]
        if not head.barrier:
            s, v = self._state()
            head.remaining = max(head.remaining - s, 0.0)
            head.entry_sqr = v * v
            self._phases, self._durs, self._pi, self._pt, self._ps0 = [], [], 0, 0.0, 0.0
        if reset_planned:
            self._planned = 0
        self._recalculate()
        self._profile_head(math.sqrt(head.entry_sqr) if not head.barrier else 0.0)

    def _recalculate(self) -> None:
        """Grbl ``planner_recalculate``: reverse then forward pass from the planned pointer."""
        blocks = self._blocks
        last = len(blocks) - 1
        planned = self._planned
        if last <= planned:
            return
        cur = blocks[last]
        cur.entry_sqr = min(cur.max_entry_sqr, 2.0 * cur.accel * cur.remaining)
        i = last - 1
        while i > planned:
            nxt = cur
            cur = blocks[i]
            if cur.entry_sqr != cur.max_entry_sqr:
                e = nxt.entry_sqr + 2.0 * cur.accel * cur.remaining
                cur.entry_sqr = e if e < cur.max_entry_sqr else cur.max_entry_sqr
            i -= 1
        nxt = blocks[planned]
        for i in range(planned + 1, last + 1):
            cur = nxt
            nxt = blocks[i]
            if cur.entry_sqr < nxt.entry_sqr:
                e = cur.entry_sqr + 2.0 * cur.accel * cur.remaining
                if e < nxt.entry_sqr:
                    nxt.entry_sqr = e
                    planned = i
            if nxt.entry_sqr == nxt.max_entry_sqr:
                planned = i
        self._planned = planned

    # ------------------------------------------------------------------ execution
    def _exit_sqr(self) -> float:
        return self._blocks[1].entry_sqr if len(self._blocks) > 1 else 0.0

    def _profile_head(self, v: float) -> None:
        """Mark the head block's profile to be computed from speed ``v`` (mm/s) when next needed."""
        self._v_start = v
        self._dirty = True
        self._pi, self._pt, self._ps0 = 0, 0.0, 0.0

    def _ensure_profile(self) -> None:
        """Compute the head block's phases (deferred so that a burst of pushes costs one profile)."""
        if not self._dirty:
            return
        self._dirty = False
        v = self._v_start
        b = self._blocks[0]
        self._pi, self._pt, self._ps0 = 0, 0.0, 0.0
        self._stops_mid = False
        if b.barrier or self.held:
            self._phases, self._durs = [], []
            return
        if self.holding:
            self._phases, self._stops_mid = hold_phases(v, b.remaining, b.accel)
        else:
            self._phases = block_phases(v, b.remaining, math.sqrt(self._exit_sqr()), self._nominal(b), b.accel)
        self._durs = [phase_time(p) for p in self._phases]

    def _load_head(self, v: float) -> None:
        b = self._blocks[0]
        b.remaining = b.length
        planned_entry = b.entry_sqr
        b.entry_sqr = v * v
        if self.holding and v <= 0.0 and not b.barrier:
            self.held = True
        if not b.barrier and len(self._blocks) > 1 and abs(b.entry_sqr - planned_entry) > 1e-9 * (1 + planned_entry):
            self._planned = 0  # entered faster or slower than planned (override, hold): re-plan forward
            self._recalculate()
        self._profile_head(v)

    def _finish_head(self, done: list[Move]) -> None:
        b = self._blocks.popleft()
        self._planned = max(self._planned - 1, 0)
        v = 0.0 if b.barrier or not self._phases else self._phases[-1][1]
        done.append(b.move)
        done.extend(b.riders)
        self._rest = b.move.end
        if self._blocks:
            self._load_head(v)
        else:
            self._phases, self._durs, self._pi, self._pt, self._ps0 = [], [], 0, 0.0, 0.0
            self._dry = not b.barrier

    def advance(self, dt: float) -> list[Move]:
        """Run ``dt`` seconds of simulated time; return the moves completed, in order."""
        done = self._pending
        self._pending = []
        self.time += dt
        t = dt
        blocks = self._blocks
        while t > 0.0 and blocks and not self.held:
            b = blocks[0]
            if b.barrier:
                if self.holding:  # a hold during a dwell pauses it (Grbl suspends in delay_sec)
                    self.held = True
                    break
                if b.dwell_left > t:
                    b.dwell_left -= t
                    break
                t -= b.dwell_left
                self._finish_head(done)
                continue
            if self._dirty:
                self._ensure_profile()
            if self._pi >= len(self._phases):
                if self._stops_mid:
                    self.held = True
                    break
                self._finish_head(done)
                continue
            left = self._durs[self._pi] - self._pt
            if t >= left:
                t -= left
                self._ps0 += self._phases[self._pi][2]
                self._pi += 1
                self._pt = 0.0
            else:
                self._pt += t
                t = 0.0
        if blocks and not self.held and not blocks[0].barrier and not self._dirty \
                and self._pi >= len(self._phases):
            # the profile ended exactly at dt: finish now so completion is reported promptly
            if self._stops_mid:
                self.held = True
            else:
                self._finish_head(done)
        return done

    def run_head(self) -> tuple[float, list[Move]]:
        """Run until the head block completes (ideal-feeder stepping); ``(seconds, moves done)``."""
        done = self._pending
        self._pending = []
        if not self._blocks or self.held:
            return 0.0, done
        b = self._blocks[0]
        if b.barrier:
            t = b.dwell_left
        else:
            self._ensure_profile()
            t = (self._durs[self._pi] - self._pt if self._pi < len(self._durs) else 0.0) \
                + sum(self._durs[self._pi + 1:])
        self.time += t
        self._finish_head(done)
        return t, done

    # ------------------------------------------------------------------ hold / resume / reset
    def hold(self) -> None:
        """Feed hold: decelerate at the acceleration limit to a stop (``held`` when stopped)."""
        if self.holding:
            return
        self.holding = True
        if not self._blocks or self._blocks[0].barrier:
            self.held = True
            return
        self._replan(reset_planned=False)

    def resume(self) -> None:
        """Cycle start after a completed hold: re-plan from standstill and go on (ignored otherwise)."""
        if not self.held:
            return
        self.held = self.holding = False
        if self._blocks and not self._blocks[0].barrier:
            self._replan(reset_planned=True)

    def reset(self) -> None:
        """Stop dead (position stays where the tool is), drop every block, overrides back to 100 %."""
        self._rest = self.position
        self._blocks.clear()
        self._pending = []
        self._phases, self._durs, self._pi, self._pt, self._ps0 = [], [], 0, 0.0, 0.0
        self._planned = 0
        self._prev_unit = None
        self._prev_nominal = 0.0
        self._feed_ovr = self._rapid_ovr = 100
        self.holding = self.held = False
        self._dry = False
        self._stops_mid = False
        self._dirty = False


__all__ = ["Planner", "MINIMUM_FEED_RATE"]
