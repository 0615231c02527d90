"""A VFD spindle on Modbus RTU beside any machine backend (a GRBL machine): M3/M4/M5 and S in the
program drive the VFD, and the stream waits for the spindle to reach speed.

The program is streamed in segments that end before each line that changes the spindle (direction,
on/off, or S while on). Each segment ends with ``G4 P0``: Grbl answers it only once all motion before
it has run (``mc_dwell`` synchronises the buffer). Then the VFD is commanded, and the next segment,
starting with the changing line, goes out once the VFD reports the speed. The inserted line has
source number 0, so the journal does not record it. Speeds rpm, times s.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

from cellctl.errors import GcodeError
from cellctl.gcode import Interpreter, ModalState
from cellctl.machine.backend import MachineBackend, MachineInfo
from cellctl.machine.snapshot import JOB_ERROR, JOB_FINISHED, JOB_RUNNING, JOB_STOPPED, Job, MachineSnapshot
from drivers.grbl.program import ProgramLine
from drivers.modbus.vfd import VfdSpindle

log = logging.getLogger("cellctl.machine.vfd")
SYNC_LINE = "G4P0"


def spindle_command(state: ModalState) -> tuple[float, int]:
    """(rpm, direction) a modal state asks of the spindle: +1 M3, -1 M4, 0 M5."""
    direction = {"M3": 1, "M4": -1}.get(state.spindle, 0)
    return (state.speed if direction else 0.0, direction)


class SpindleSegments:
    """Cuts a lazy program into segments at spindle changes (constant memory)."""

    def __init__(self, lines: Iterable[ProgramLine]) -> None:
        self._it = iter(lines)
        self._interp = Interpreter()
        self._held: ProgramLine | None = None
        self.pending: tuple[float, int] | None = None   # spindle command due before the next segment
        self.exhausted = False

    def segment(self) -> Iterator[ProgramLine]:
        """The next segment's lines, ending with a motion sync when a spindle change follows."""
        if self._held is not None:
            held, self._held = self._held, None
            yield held
        for pl in self._it:
            before = spindle_command(self._interp.state)
            try:
                self._interp.execute(pl.text, pl.source)
            except GcodeError:
                yield pl   # the controller will say what is wrong with it
                continue
            after = spindle_command(self._interp.state)
            if after != before:
                self._held = pl
                self.pending = after
                yield ProgramLine(SYNC_LINE, 0)
                return
            yield pl
        self.exhausted = True


class _SegmentObserver:
    """Forwards the inner job's events to the real observer; hides the end of intermediate segments."""

    def __init__(self, gate: VfdGatedMachine) -> None:
        self.gate = gate

    def on_sent(self, line: ProgramLine) -> None:
        obs = self.gate.job_observer()
        if obs is not None and line.source > 0:
            obs.on_sent(line)

    def on_ack(self, line: ProgramLine, ok: bool, code: int | None) -> None:
        if line.source <= 0:
            return
        self.gate.program_acked += 1
        obs = self.gate.job_observer()
        if obs is not None:
            obs.on_ack(line, ok, code)

    def on_position(self, line: int, mpos: tuple[float, float, float], state: str) -> None:
        obs = self.gate.job_observer()
        if obs is not None:
            obs.on_position(line, mpos, state)

    def on_end(self, job_state: str, message: str) -> None:
        self.gate.segment_ended(job_state, message)

    def flush(self) -> None:
        obs = self.gate.job_observer()
        if obs is not None and hasattr(obs, "flush"):
            obs.flush()


class VfdGatedMachine(MachineBackend):
    """Wraps ``inner`` (e.g. a GRBL machine); ``spindle`` is the VFD on its own Modbus link."""

    def __init__(self, inner: MachineBackend, spindle: VfdSpindle, check_s: float = 0.05) -> None:
        self.inner = inner
        self.spindle = spindle
        self.check_s = check_s
        self._job: Job | None = None
        self._segs: SpindleSegments | None = None
        self._waiting_since: float | None = None
        self._last_check = 0.0
        self._ended: tuple[str, str] | None = None
        self.program_acked = 0      # program lines answered (the inserted sync lines not counted)
        self.spindle_changes = 0
        self.spindle_events: list[tuple[str, float, float]] = []   # (what, rpm, monotonic time) for reports and tests

    def __getattr__(self, name: str):  # noqa: ANN204 - the inner backend's extras (read_info, link, settings ...)
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    # the inner backend's identity and job support (class attributes of MachineBackend would hide them)
    @property
    def kind(self) -> str:  # type: ignore[override]
        return self.inner.kind

    @property
    def url(self) -> str:  # type: ignore[override]
        return self.inner.url

    @property
    def resumes_itself(self) -> bool:  # type: ignore[override]
        return self.inner.resumes_itself

    @property
    def reset_pending(self) -> bool:
        return self.inner.reset_pending

    def machine_info(self) -> MachineInfo:
        return self.inner.machine_info()

    def set_job_dir(self, path: Path | None) -> None:
        self.inner.set_job_dir(path)

    def report_extras(self) -> dict[str, Any]:
        return {**self.inner.report_extras(), "spindle_changes": self.spindle_changes}

    def job_observer(self):  # noqa: ANN201 - a JobObserver or None
        return self._job.observer if self._job is not None else None

    # --- lifecycle ----------------------------------------------------------------------------

    def connect(self) -> None:
        self.inner.connect()
        self.spindle.link.connect()

    def close(self) -> None:
        self.inner.close()
        self.spindle.link.close()

    def rearm(self) -> None:
        self.inner.rearm()

    def on_link_lost(self, err: Exception) -> None:
        handler = getattr(self.inner, "on_link_lost", None)
        if handler is not None:
            handler(err)

    # --- jobs ---------------------------------------------------------------------------------

    def start(self, job: Job) -> None:
        self._job = job
        self._segs = SpindleSegments(job.lines)
        self._ended = None
        self.program_acked = self.spindle_changes = 0
        self._waiting_since = None
        self._start_segment()

    def _start_segment(self) -> None:
        assert self._job is not None and self._segs is not None
        j = self._job
        self.spindle_events.append(("segment", self.spindle.target_rpm, time.monotonic()))
        self.inner.start(Job(lines=self._segs.segment(), total=j.total, name=j.name, check=j.check,
                             observer=_SegmentObserver(self), estimate_s=j.estimate_s))

    def segment_ended(self, job_state: str, message: str) -> None:
        """Called when a segment's inner job ends."""
        if job_state == JOB_FINISHED and self._segs is not None and self._segs.pending is not None:
            rpm, direction = self._segs.pending
            self._segs.pending = None
            self.spindle.set(rpm, direction)
            self.spindle_changes += 1
            self.spindle_events.append(("spindle", rpm * direction, time.monotonic()))
            self._waiting_since = time.monotonic()
            return
        if job_state != JOB_FINISHED and self.spindle.direction:
            self.spindle.set(0.0, 0)   # the job stopped: do not leave the spindle running
        if job_state == JOB_FINISHED:
            message = f"finished: {self.program_acked} lines, {self.spindle_changes} spindle changes"
        self._finish(job_state, message)

    def _finish(self, job_state: str, message: str) -> None:
        self._ended = (job_state, message)
        obs = self.job_observer()
        if obs is not None:
            obs.on_end(job_state, message)

    def busy(self) -> bool:
        return self._waiting_since is not None or self.inner.busy()

    def service(self, now: float) -> None:
        if self._waiting_since is None:
            self.inner.service(now)
            return
        time.sleep(0.005)
        if now - self._last_check < self.check_s:
            return
        self._last_check = now
        if self.spindle.at_speed():
            self.spindle_events.append(("at speed", self.spindle.output_rpm(), time.monotonic()))
            self._waiting_since = None
            self._start_segment()
        elif now - self._waiting_since > self.spindle.config.timeout:
            self._waiting_since = None
            self.spindle.set(0.0, 0)
            self._finish(JOB_ERROR, f"spindle did not reach {self.spindle.target_rpm:.0f} rpm within "
                                    f"{self.spindle.config.timeout:g} s")

    def snapshot(self) -> MachineSnapshot:
        snap = self.inner.snapshot()
        if self._job is None:
            return snap
        total = self._job.total
        fields: dict = {"lines_total": total, "lines_acked": self.program_acked,
                        "progress": min(1.0, self.program_acked / total) if total else 0.0}
        if self._waiting_since is not None:
            fields.update(job=JOB_RUNNING, message=f"waiting for the spindle to reach "
                                                   f"{self.spindle.target_rpm:.0f} rpm")
        elif self._ended is not None:
            fields.update(job=self._ended[0], message=self._ended[1])
        return replace(snap, **fields)

    # --- intents (delegated) ------------------------------------------------------------------

    def hold(self) -> None:
        self.inner.hold()

    def resume(self) -> None:
        self.inner.resume()

    def stop(self) -> None:
        if self._waiting_since is not None:
            self._waiting_since = None
            self.spindle.set(0.0, 0)
            self._finish(JOB_STOPPED, "stopped by the operator while the spindle spun up")
            return
        self.inner.stop()

    def reset(self) -> None:
        self.inner.reset()

    def jog(self, dx: float, dy: float, dz: float, feed: float) -> Any:
        return self.inner.jog(dx, dy, dz, feed)

    def jog_cancel(self) -> None:
        self.inner.jog_cancel()

    def override(self, kind: str, percent: int) -> None:
        self.inner.override(kind, percent)

    def unlock(self) -> Any:
        return self.inner.unlock()

    def home(self) -> Any:
        return self.inner.home()

    def zero(self, axes: str = "XYZ") -> Any:
        return self.inner.zero(axes)
