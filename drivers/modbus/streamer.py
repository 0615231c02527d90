"""Stream motion blocks into a Modbus controller's ring, flow-controlled by its status registers.

Block ``i`` of a job (0-based) goes into the ring with sequence number ``origin.seq0 + i + 1``. The
controller accepts a slot only when its sequence number is the next one and ignores a rewrite of an
accepted one, so a write whose answer was lost can be repeated safely, and after a reconnect the
controller's ``accepted`` and ``executed`` counts say exactly where the job is: nothing is sent twice,
nothing skipped. Times in s.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

from cellctl.errors import ControllerAlarm, DeviceError
from cellctl.modbus_profiles import ControllerStatus, MotionBlock, RegisterMap, decode_status, encode_block
from drivers.modbus.link import ModbusExceptionResponse, ModbusLink

log = logging.getLogger("cellctl.modbus")
ILLEGAL_VALUE = 3


@dataclass(frozen=True)
class JobOrigin:
    """Where a job starts in the controller's counters: block i has seq ``seq0 + i + 1``."""

    job_id: int
    seq0: int
    exec0: int


@dataclass(frozen=True)
class StreamProgress:
    """A snapshot for a UI or a journal: blocks of this job sent (accepted) and executed."""

    total: int
    sent: int
    executed: int
    status: ControllerStatus


@dataclass
class StreamReport:
    """How a stream went. ``state``: done | stopped | alarm | frozen (the heartbeat stopped)."""

    state: str
    total: int
    sent: int
    executed: int
    elapsed_s: float
    writes: int
    status_reads: int
    timeouts: int
    reconnects: int
    busy: int
    origin: dict
    last_status: dict

    def to_dict(self) -> dict:
        return asdict(self)


class ModbusStreamer:
    """Streams one job's blocks; :meth:`hold`, :meth:`resume`, :meth:`stop` may be called from any thread."""

    def __init__(self, link: ModbusLink, rmap: RegisterMap, blocks: list[MotionBlock], *, poll: float = 0.005,
                 idle_poll: float = 0.05, heartbeat_timeout: float | None = 3.0,
                 on_progress: Callable[[StreamProgress], None] | None = None) -> None:
        """``poll`` s between status reads while the ring is full; ``idle_poll`` once everything is sent;
        a job ends ``frozen`` when the heartbeat register has not changed for ``heartbeat_timeout`` s
        (None, or a map without a heartbeat, disables the check)."""
        self.heartbeat_timeout = heartbeat_timeout if "heartbeat" in rmap.status else None
        self._beat: tuple[int, float] | None = None
        self.link = link
        self.rmap = rmap
        self.blocks = blocks
        self.poll = poll
        self.idle_poll = idle_poll
        self.on_progress = on_progress
        self._commands: list[str] = []
        self._cmd_lock = threading.Lock()
        self.writes = 0
        self.status_reads = 0
        self.last_status: ControllerStatus | None = None
        self.report: StreamReport | None = None

    # --- intents ------------------------------------------------------------------------------

    def _queue(self, name: str) -> None:
        with self._cmd_lock:
            self._commands.append(name)

    def hold(self) -> None:
        self._queue("hold")

    def resume(self) -> None:
        self._queue("resume")

    def stop(self) -> None:
        self._queue("stop")

    # --- controller access --------------------------------------------------------------------

    def read_status(self) -> ControllerStatus:
        """One read of every status register."""
        lo, n = self.rmap.status_span()
        regs = self.link.read(lo, n, self.rmap.status_function)
        self.status_reads += 1
        self.last_status = decode_status(regs, self.rmap, lo)
        return self.last_status

    def command(self, name: str) -> None:
        """Write one command (start, hold, resume, stop, reset_alarm) to the command register."""
        self.link.write(self.rmap.control["command"].address, [self.rmap.commands[name]])

    def read_job(self) -> int | None:
        job = self.rmap.control.get("job")
        return None if job is None else self.link.read(job.address, 1)[0]

    def begin(self, job_id: int) -> JobOrigin:
        """Claim the controller for a new job: it must be idle without an alarm."""
        st = self.read_status()
        if st.state == "alarm":
            raise ControllerAlarm(f"{self.link.spec}: controller in alarm {st.alarm} (line {st.line}); "
                                  "reset it first", code=st.alarm)
        if st.state != "idle" or st.free != self.rmap.slots:
            raise DeviceError(f"{self.link.spec}: controller busy (state {st.state}, {self.rmap.slots - st.free} "
                              "blocks queued); stop it or --resume the job")
        job = self.rmap.control.get("job")
        if job is not None:
            self.link.write(job.address, [job_id & 0xFFFF])
        return JobOrigin(job_id & 0xFFFF, st.accepted, st.executed)

    def reattach(self, origin: JobOrigin, executed_known: int) -> tuple[JobOrigin, str]:
        """The origin to continue a job with after the streaming process died.

        A controller still running the job (same job id, not idle) is the truth: continue after its
        last accepted block. A controller that was stopped or restarted dropped what it had queued:
        continue after the last executed block (its own count, or ``executed_known`` from a journal
        when the job id no longer matches). Returns (origin, how).
        """
        st = self.read_status()
        if st.state == "alarm":
            raise ControllerAlarm(f"{self.link.spec}: controller in alarm {st.alarm} (line {st.line}); "
                                  "reset it before resuming", code=st.alarm)
        job = self.read_job()
        same = job is None or job == origin.job_id
        if same and st.accepted - origin.seq0 <= len(self.blocks) and st.executed >= origin.exec0:
            done = st.executed - origin.exec0
            if st.state != "idle":
                return origin, f"controller still has the job: {done} executed, continuing after block " \
                               f"{st.accepted - origin.seq0}"
            if st.free == self.rmap.slots:
                new = JobOrigin(origin.job_id, st.accepted - done, st.executed - done)
                return new, f"controller stopped the job: resending from block {done}"
        k = min(max(executed_known, 0), len(self.blocks))
        if self.rmap.control.get("job") is not None:
            self.link.write(self.rmap.control["job"].address, [origin.job_id])
        if st.state != "idle":
            self.command("stop")
            st = self.read_status()
        return JobOrigin(origin.job_id, st.accepted - k, st.executed - k), \
            f"controller lost the job: resending from block {k} (journal)"

    # --- the loop -----------------------------------------------------------------------------

    def open_job(self, origin: JobOrigin) -> None:
        """Get ready to stream from the controller's counts (its ``accepted`` says what it has)."""
        self.origin = origin
        self.t0 = time.monotonic()
        st = self.read_status()
        self.next_i = st.accepted - origin.seq0
        if not 0 <= self.next_i <= len(self.blocks):
            raise DeviceError(f"{self.link.spec}: controller's block count {st.accepted} does not match the job "
                              f"(origin {origin.seq0}, {len(self.blocks)} blocks)")
        self.free = st.free
        self.started = st.state != "idle"
        self.state: str | None = None
        self._last_progress = 0.0

    def step(self) -> str | None:
        """One unit of work (a block write or a status read); the end state once the job is over."""
        if self.state is not None:
            return self.state
        rmap, total, origin = self.rmap, len(self.blocks), self.origin
        if self._apply_commands():
            return self._finish("stopped", self.read_status())
        st = self.last_status
        assert st is not None
        if self.next_i < total and self.free > 0 and st.state != "alarm":
            seq = origin.seq0 + self.next_i + 1
            slot = (seq - 1) % rmap.slots
            n = min(self.free, rmap.blocks_per_write, total - self.next_i, rmap.slots - slot)
            regs: list[int] = []
            for k in range(n):
                regs += encode_block(self.blocks[self.next_i + k], seq + k, rmap)
            try:
                self.link.write(rmap.slot_address(seq), regs)
                self.writes += 1
                self.next_i += n
                self.free -= n
            except ModbusExceptionResponse as err:
                if err.code != ILLEGAL_VALUE:
                    raise
                self.free = 0   # out of step (a gap): the status read resynchronises
            if not self.started and (self.next_i == total or self.free == 0):
                self.command("start")
                self.started = True
            return None
        st = self.read_status()
        if st.state == "alarm":
            return self._finish("alarm", st)
        now = time.monotonic()
        if self.heartbeat_timeout is not None:
            if self._beat is None or self._beat[0] != st.heartbeat:
                self._beat = (st.heartbeat, now)
            elif now - self._beat[1] > self.heartbeat_timeout:
                return self._finish("frozen", st)   # it answers, but its program is not running
        self.next_i = max(0, st.accepted - origin.seq0)
        self.free = st.free
        executed = st.executed - origin.exec0
        if self.on_progress is not None and now - self._last_progress > 0.05:
            self.on_progress(StreamProgress(total, self.next_i, executed, st))
            self._last_progress = now
        if executed >= total:
            if st.state == "run":           # it stays run when its ring runs dry: hand it back idle
                self.command("stop")
                st = self.read_status()
            return self._finish("done", st)
        if self.started and st.state == "idle":
            return self._finish("stopped", st)   # stopped from elsewhere (panel, another master)
        if self.next_i >= total:
            time.sleep(self.idle_poll)
        elif self.free == 0:
            time.sleep(self.poll)
        return None

    def _finish(self, state: str, st: ControllerStatus) -> str:
        self.state = state
        c = self.link.counters
        origin = self.origin
        self.report = StreamReport(
            state=state, total=len(self.blocks), sent=max(0, st.accepted - origin.seq0),
            executed=st.executed - origin.exec0, elapsed_s=time.monotonic() - self.t0, writes=self.writes,
            status_reads=self.status_reads, timeouts=c.timeouts, reconnects=c.reconnects, busy=c.busy,
            origin=asdict(origin), last_status=asdict(st))
        if self.on_progress is not None:
            self.on_progress(StreamProgress(len(self.blocks), self.report.sent, self.report.executed, st))
        return state

    def run(self, origin: JobOrigin) -> StreamReport:
        """Stream until every block of the job is executed, the job is stopped, or an alarm."""
        self.open_job(origin)
        while self.step() is None:
            pass
        assert self.report is not None and self.last_status is not None
        st = self.last_status
        if self.state == "alarm":
            raise ControllerAlarm(f"{self.link.spec}: controller alarm {st.alarm} at line {st.line}", code=st.alarm)
        if self.state == "frozen":
            raise DeviceError(f"{self.link.spec}: controller heartbeat stuck at {st.heartbeat} for over "
                              f"{self.heartbeat_timeout:g} s: it answers but its program is not running")
        return self.report

    def _apply_commands(self) -> bool:
        with self._cmd_lock:
            cmds, self._commands = self._commands, []
        for name in cmds:
            self.command(name)
            if name == "stop":
                return True
        return False
