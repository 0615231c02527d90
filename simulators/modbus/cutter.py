"""The Modbus cutter's controller logic, free of any server: registers in, motion in simulated time out.

:class:`CutterModel` owns the register file of one Modbus motion controller laid out by a
:class:`~cellctl.modbus_profiles.RegisterMap`: the host writes blocks into the ring and commands into
the command register (:meth:`on_write` validates and accepts them), the model executes accepted
blocks with :class:`cellctl.motion.Planner` in simulated time (:meth:`tick`) and publishes its status
registers (:meth:`publish`). Lengths mm (machine coordinates), feeds mm/min, times s.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from cellctl.gcode import Block
from cellctl.modbus_profiles import ControllerStatus, MotionBlock, RegisterMap, decode_block, encode_status
from cellctl.motion import Planner, moves_from_blocks
from cellctl.profile import MachineProfile

# Modbus exception codes the controller answers with
ILLEGAL_FUNCTION, ILLEGAL_ADDRESS, ILLEGAL_VALUE, DEVICE_BUSY = 1, 2, 3, 6
MODES = {"rapid": "G0", "line": "G1", "arc_cw": "G2", "arc_ccw": "G3", "dwell": "G4"}
SpindleHook = Callable[[float, int], None]   # (S, aux bit mask) when an output block executes


@dataclass
class _InFlight:
    """A block handed to the executor: motion blocks wait for ``remaining`` planner moves."""

    seq: int
    block: MotionBlock
    start: tuple[float, float, float]
    remaining: int
    pending: deque = field(default_factory=deque)   # planner moves not yet pushed
    dwell_left: float = 0.0


@dataclass
class CutterCounters:
    """What the model has done, for tests and benchmarks."""

    accepted: int = 0
    duplicates: int = 0
    rejected: int = 0
    commands: list[str] = field(default_factory=list)


class CutterModel:
    """A Modbus motion controller with a ring of blocks, executing in simulated time (s)."""

    def __init__(self, rmap: RegisterMap, machine: MachineProfile,
                 on_executed: Callable[[dict], None] | None = None,
                 on_spindle: SpindleHook | None = None) -> None:
        self.rmap = rmap
        self.machine = machine
        self.planner = Planner(machine.kinematics)
        self.on_executed = on_executed
        self.on_spindle = on_spindle
        self.state = "idle"
        self.alarm = 0
        self.executed = 0
        self.accepted = 0
        self.job = 0
        self.heartbeat = 0
        self.spindle = 0.0
        self.aux = 0
        self.line = 0
        self.ring: deque[tuple[int, MotionBlock]] = deque()
        self.inflight: deque[_InFlight] = deque()
        self.counters = CutterCounters()
        self.busy_time = 0.0   # simulated s spent executing (moving or dwelling), for run-time checks
        self._step = 0.02      # simulated s per planner advance, adapted to the moves' durations
        self.executed_records: list[dict] = []
        self._tail = tuple(self.planner.position)   # end of the last block handed to the planner, mm

    # --- host side ----------------------------------------------------------------------------

    def on_write(self, address: int, values: list[int]) -> int | None:
        """Validate and apply a host write of holding registers; a Modbus exception code or None."""
        rmap = self.rmap
        end = address + len(values)
        ring_lo, ring_hi = rmap.ring_base, rmap.ring_base + rmap.slots * rmap.stride
        if address < ring_hi and end > ring_lo:
            if address < ring_lo or end > ring_hi:
                return ILLEGAL_ADDRESS
            return self._write_slots(address, values)
        for name, fld in rmap.status.items():
            if address < fld.address + fld.width and end > fld.address:
                return ILLEGAL_ADDRESS   # status registers are read-only
        job = rmap.control.get("job")
        if job is not None and address <= job.address < end:
            self.job = values[job.address - address]
        cmd = rmap.control["command"]
        if address <= cmd.address < end:
            code = values[cmd.address - address]
            names = {v: k for k, v in rmap.commands.items()}
            if code and code not in names:
                return ILLEGAL_VALUE
            if code:
                self.command(names[code])
        return None

    def _write_slots(self, address: int, values: list[int]) -> int | None:
        rmap = self.rmap
        if (address - rmap.ring_base) % rmap.stride or len(values) % rmap.stride:
            return ILLEGAL_ADDRESS
        slots = [decode_block(values[i:i + rmap.stride], rmap) for i in range(0, len(values), rmap.stride)]
        first_slot = (address - rmap.ring_base) // rmap.stride
        expect = self.accepted
        new: list[tuple[int, MotionBlock]] = []
        for k, (seq, blk) in enumerate(slots):
            if (seq - 1) % rmap.slots != (first_slot + k) % rmap.slots or seq == 0:
                self.counters.rejected += 1
                return ILLEGAL_ADDRESS   # a block in the wrong slot
            if seq <= expect and not new:
                continue                 # a rewrite of an accepted block (lost reply): ignore it
            if seq != expect + 1:
                self.counters.rejected += 1
                return ILLEGAL_VALUE     # a gap: a block would be skipped
            if blk.kind == "unknown":
                self.counters.rejected += 1
                return ILLEGAL_VALUE
            new.append((seq, blk))
            expect = seq
        if len(new) > self.free():
            self.counters.rejected += 1
            return DEVICE_BUSY
        self.counters.duplicates += len(slots) - len(new)
        if self.state == "alarm":
            return DEVICE_BUSY if new else None
        for seq, blk in new:
            self.accepted = seq
            self.counters.accepted += 1
            if not self.machine.envelope.contains(blk.end) and blk.kind in MODES:
                self._raise_alarm("envelope", blk)
                return None
            self.ring.append((seq, blk))
        return None

    def command(self, name: str) -> None:
        """Apply one command: start, hold, resume, stop, reset_alarm."""
        self.counters.commands.append(name)
        if name == "start" and self.state == "idle":
            self.state = "run"
        elif name == "hold" and self.state in ("run", "idle"):
            self.planner.hold()
            self.state = "hold"
        elif name == "resume" and self.state in ("hold", "held"):
            self.planner.resume()
            self.state = "run"
        elif name == "stop" and self.state != "alarm":
            self._drop_all()
            self.state = "idle"
        elif name == "reset_alarm" and self.state == "alarm":
            self.alarm = 0
            self.state = "idle"

    def free(self) -> int:
        """Empty ring slots."""
        return self.rmap.slots - len(self.ring)

    # --- controller side ----------------------------------------------------------------------

    def tick(self, dt: float, quantum: float = 0.02) -> None:
        """Advance the controller by ``dt`` s of simulated time, refilling the planner between steps of
        at most ``max(quantum, dt/20)`` s (shorter while the moves are short)."""
        self.heartbeat = (self.heartbeat + 1) & 0xFFFF
        if self.state in ("idle", "alarm"):
            return
        step_max = max(quantum, dt / 20.0)
        remaining = dt
        while self.state not in ("idle", "alarm"):
            self._feed_planner()
            head = self.inflight[0] if self.inflight else None
            if head is not None and head.remaining == 0 and self.planner.is_empty():
                if head.block.kind == "dwell" and head.dwell_left > 1e-12:
                    if self.state != "run" or remaining <= 0:
                        break
                    used = min(remaining, head.dwell_left)
                    head.dwell_left -= used
                    remaining -= used
                    self.busy_time += used
                    continue
                self._complete(self.inflight.popleft())
                continue
            if remaining <= 1e-12 or self.planner.is_empty():
                break
            step = min(remaining, self._step, step_max)
            done = self.planner.advance(step)
            for _ in done:
                self._move_done()
            remaining -= step
            self.busy_time += step
            # refill after every completed move, as Grbl's main loop does: a step that completed
            # several moves ran them with less look-ahead than Grbl would have had, so halve it; a step
            # that completed none may grow
            if len(done) > 1:
                self._step = max(self._step / 2.0, 1e-5)
            elif not done:
                self._step = min(self._step * 2.0, step_max)
        if self.state == "hold" and (self.planner.held or self.planner.is_empty()):
            self.state = "held"

    def _feed_planner(self) -> None:
        """Hand ring blocks to the planner; outputs and dwells wait until motion before them is done."""
        if self.state not in ("run", "hold"):
            return
        while True:
            last = self.inflight[-1] if self.inflight else None
            if last is not None and last.pending:
                while last.pending and self.planner.free() > 0:
                    self.planner.push(last.pending.popleft())
                if last.pending:
                    return
            if not self.ring:
                return
            if last is not None and last.block.kind in ("output", "dwell"):
                return   # behind an output/dwell: synchronise
            seq, blk = self.ring[0]
            if blk.kind in ("output", "dwell"):
                if self.inflight:
                    return
                self.ring.popleft()
                self.inflight.append(_InFlight(seq, blk, self._tail, 0, deque(), blk.dwell))
                continue
            gblock = self._gcode_block(blk)
            if self.state == "alarm":
                return
            moves = moves_from_blocks([gblock], self.machine.kinematics)
            self.ring.popleft()
            self.inflight.append(_InFlight(seq, blk, self._tail, len(moves), deque(moves)))
            self._tail = blk.end
            if not moves:
                self._complete(self.inflight.pop())

    def _move_done(self) -> None:
        for entry in self.inflight:
            if entry.remaining > 0:
                entry.remaining -= 1
                break
        while self.inflight and self.inflight[0].remaining == 0 and self.inflight[0].block.kind in MODES \
                and self.inflight[0].block.kind != "dwell":
            self._complete(self.inflight.popleft())

    def _complete(self, entry: _InFlight) -> None:
        blk = entry.block
        self.executed += 1
        self.line = blk.line
        if blk.kind == "output":
            self.spindle, self.aux = blk.spindle, blk.aux
            if self.on_spindle is not None:
                self.on_spindle(blk.spindle, blk.aux)
            return
        if blk.kind != "dwell":
            self.spindle = blk.spindle or self.spindle
        end = entry.start if blk.kind == "dwell" else blk.end
        rec = {"line": blk.line, "start": list(entry.start), "end": list(end), "mode": MODES[blk.kind],
               "feed": blk.feed, "wco": [0.0, 0.0, 0.0]}
        self.executed_records.append(rec)
        if self.on_executed is not None:
            self.on_executed(rec)

    def _gcode_block(self, blk: MotionBlock) -> Block:
        start = self._tail
        if blk.kind in ("arc_cw", "arc_ccw"):
            r0 = math.hypot(start[0] - blk.cx, start[1] - blk.cy)
            r1 = math.hypot(blk.x - blk.cx, blk.y - blk.cy)
            if abs(r0 - r1) > max(0.005, 0.001 * r0):
                self._raise_alarm("bad_block", blk)
                return Block(kind="line", line=blk.line, start=start, end=start, feed=1.0, mode="G1")
            return Block(kind="arc", line=blk.line, start=start, end=blk.end, feed=blk.feed,
                         mode=MODES[blk.kind], center=(blk.cx, blk.cy, start[2]), plane="G17")
        kind = "rapid" if blk.kind == "rapid" else "line"
        return Block(kind=kind, line=blk.line, start=start, end=blk.end,
                     feed=0.0 if kind == "rapid" else blk.feed, mode=MODES[blk.kind])

    def _raise_alarm(self, name: str, blk: MotionBlock) -> None:
        self.alarm = self.rmap.alarms.get(name, 1)
        self.line = blk.line
        self._drop_all()
        self.state = "alarm"

    def _drop_all(self) -> None:
        self.planner.reset()
        self.ring.clear()
        self.inflight.clear()
        self._tail = tuple(self.planner.position)

    # --- registers ----------------------------------------------------------------------------

    def status(self) -> ControllerStatus:
        """The status the controller publishes now."""
        pos = tuple(float(p) for p in self.planner.position)
        return ControllerStatus(
            state=self.state, executed=self.executed, accepted=self.accepted, free=self.free(),
            alarm=self.alarm, write_index=self.accepted % self.rmap.slots, position=pos,  # type: ignore[arg-type]
            line=self.line, heartbeat=self.heartbeat, spindle=int(round(self.spindle)) & 0xFFFF,
            aux=self.aux, capacity=self.rmap.slots)

    def publish(self, registers: list[int], start_address: int = 0) -> None:
        """Write the status registers into a register list whose first entry is ``start_address``."""
        for addr, words in encode_status(self.status(), self.rmap).items():
            i = addr - start_address
            registers[i:i + len(words)] = words
