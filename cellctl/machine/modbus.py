"""A Modbus cutter as a :class:`~cellctl.machine.MachineBackend`, so a :class:`MachineController`
(the CLI, the terminal UI) drives it exactly like a GRBL machine.

The program's lines go through :func:`cellctl.machine.modbus_program.program_blocks`; the job's observer (the
journal) hears ``on_sent`` before a line's first block is written, ``on_ack`` once the controller has
executed the line's last block, ``on_position`` with each status read (throttled) and ``on_end``.
The job's place in the controller's counters (:class:`JobOrigin`) is kept in ``JOB_DIR/modbus-origin.json``
so a new process can resume after the old one died. Positions mm, times s.
"""

from __future__ import annotations

import bisect
import json
import logging
import time
from collections.abc import Iterable
from concurrent.futures import Future
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from cellctl.errors import CellError, ConfigError, ControllerAlarm, DeviceError, EnvelopeError, JournalError, LinkLost
from cellctl.fsio import atomic_write
from cellctl.gcode import Interpreter
from cellctl.machine.backend import MachineBackend, MachineInfo
from cellctl.machine.snapshot import (JOB_ALARM, JOB_ERROR, JOB_FINISHED, JOB_HOLD, JOB_LINK_LOST, JOB_NONE, JOB_RUNNING,
                                      JOB_STOPPED, AlarmInfo, Job, JobError, MachineSnapshot)
from cellctl.modbus_profiles import ControllerStatus, MotionBlock, RegisterMap, load_regmap
from cellctl.profile import MachineProfile, load_profile, store_work_origin
from drivers.grbl.program import ProgramLine
from drivers.modbus.link import ModbusLink
from cellctl.machine.modbus_program import ModbusProgram, check_lines, program_blocks
from drivers.modbus.streamer import JobOrigin, ModbusStreamer, StreamProgress

log = logging.getLogger("cellctl.machine.modbus")
ORIGIN_FILE = "modbus-origin.json"
STATE_NAMES = {"idle": "Idle", "run": "Run", "hold": "Hold:1", "held": "Hold:0", "alarm": "Alarm"}


def save_origin(job_dir: Path, origin: JobOrigin, program: str) -> None:
    """Record where the job sits in the controller's counters (atomic)."""
    with atomic_write(job_dir / ORIGIN_FILE) as fh:
        json.dump({**asdict(origin), "program": program}, fh)


def load_origin(job_dir: Path) -> JobOrigin:
    path = job_dir / ORIGIN_FILE
    try:
        data = json.loads(path.read_text())
        return JobOrigin(int(data["job_id"]), int(data["seq0"]), int(data["exec0"]))
    except OSError as err:
        raise JournalError(f"{path}: no Modbus job origin to resume from: {err.strerror}") from err
    except (ValueError, KeyError, TypeError) as err:
        raise JournalError(f"{path}: corrupt Modbus job origin: {err}") from err


class ModbusMachine(MachineBackend):
    """One Modbus motion controller at ``url`` laid out by ``rmap``; ``machine`` gives the work origin.

    ``status_timeout`` s: how long the link retries a request that gets no answer before the link
    counts as lost, and how long the controller's heartbeat may stand still before the job counts as
    frozen."""

    kind = "modbus"
    resumes_itself = True

    def __init__(self, url: str, rmap: RegisterMap | None = None, machine: MachineProfile | None = None,
                 job_dir: str | Path | None = None, poll_s: float = 0.1, slice_s: float = 0.03,
                 link: ModbusLink | None = None, status_timeout: float | None = None) -> None:
        self.rmap = rmap or load_regmap()
        self.machine = machine or load_profile()
        self.link = link or ModbusLink(url, device_id=self.rmap.device_id)
        self.heartbeat_timeout = 3.0
        if status_timeout is not None:
            if status_timeout <= 0:
                raise ConfigError(f"status timeout must be positive (s), got {status_timeout:g}")
            self.link.retry_for = status_timeout
            self.heartbeat_timeout = status_timeout
        self.url = url
        self.job_dir = Path(job_dir) if job_dir else None
        self.poll_s, self.slice_s = poll_s, slice_s
        self._status: ControllerStatus | None = None
        self.status_count = 0
        self._jog: tuple[ModbusStreamer, Future[str]] | None = None
        self.start_position: tuple[float, float, float] = (0.0, 0.0, 0.0)   # where the job's program starts, mm
        self._link_state = "closed"
        self._job: Job | None = None
        self._job_state = JOB_NONE
        self._streamer: ModbusStreamer | None = None
        self._program: ModbusProgram | None = None
        self._texts: dict[int, str] = {}
        self._cum: list[int] = []          # blocks up to and including each program line
        self._sent_lines = 0               # program lines reported on_sent
        self._acked_lines = 0              # program lines reported on_ack
        self._message = ""
        self._alarm: AlarmInfo | None = None
        self._t0 = 0.0
        self._t1: float | None = None
        self._last_poll = 0.0
        self._last_pos = 0.0

    @property
    def program(self) -> ModbusProgram | None:
        """The job's program as blocks (None before a job)."""
        return self._program

    @property
    def streamer(self) -> ModbusStreamer | None:
        """The job's streamer (its ``report`` once the job ended)."""
        return self._streamer

    # --- what the job runner asks ---------------------------------------------------------------

    def machine_info(self) -> MachineInfo:
        """The register map's name; G54 is the machine profile's work origin (the cutter has no offsets)."""
        return MachineInfo(self.rmap.name, {}, {"G54": self.machine.work_origin}, (0.0, 0.0, 0.0))

    def check_program(self, lines: Iterable[ProgramLine], name: str = "program") -> list[JobError]:
        """Every line the translation for this register map refuses (nothing is sent), as in ``$C``:
        the interpreter starts at the controller's power-up position with G54 = the work origin."""
        interp = Interpreter(position=(0.0, 0.0, 0.0), wcs={"G54": self.machine.work_origin})
        return [JobError(n, code, why) for n, code, why in
                check_lines(((pl.source, pl.text) for pl in lines), self.rmap, interp,
                            self.machine.kinematics.arc_tolerance)]

    def set_job_dir(self, path: Path | None) -> None:
        self.job_dir = Path(path) if path else None

    def report_extras(self) -> dict[str, Any]:
        out: dict[str, Any] = {"alarms": [asdict(self._alarm)] if self._alarm else [], "events": [],
                               "register_map": self.rmap.source}
        s = self._streamer
        if s is not None and s.report is not None:
            r = s.report
            out.update({"blocks_total": r.total, "blocks_executed": r.executed, "writes": r.writes,
                        "status_reads": r.status_reads, "timeouts": r.timeouts, "reconnects": r.reconnects,
                        "busy": r.busy, "blocks_per_s": round(r.executed / r.elapsed_s, 1) if r.elapsed_s else 0.0})
        return out

    # --- connection ---------------------------------------------------------------------------

    def connect(self) -> None:
        self.link.connect()
        self._link_state = "connected"
        self.status = self._scratch().read_status()

    def _scratch(self) -> ModbusStreamer:
        return ModbusStreamer(self.link, self.rmap, [])

    def close(self) -> None:
        self.link.close()
        self._link_state = "closed"

    def rearm(self) -> None:
        self.link.close()
        self.connect()
        self._message = "link re-armed"

    def on_link_lost(self, err: Exception) -> None:
        if self._jog is not None:
            fut, self._jog = self._jog[1], None
            if not fut.done():
                fut.set_exception(LinkLost(f"{self.url}: link lost during the jog: {err}"))
        self._link_state = "link lost"
        self._message = f"link lost: {err}"
        if self._job_state in (JOB_RUNNING, JOB_HOLD):
            self._end(JOB_LINK_LOST, self._message)

    # --- jobs ---------------------------------------------------------------------------------

    def _prepare(self, job: Job, start: tuple[float, float, float] | None = None) -> ModbusStreamer:
        """Convert the job (the interpreter starts at ``start``, default the controller's position)."""
        if self._job_state in (JOB_RUNNING, JOB_HOLD):
            raise DeviceError(f"{self.url}: a job is already running")
        if self._jog is not None:
            raise DeviceError(f"{self.url}: a jog is still moving; wait for it or cancel it")
        st = self._scratch().read_status()
        self.start_position = tuple(start) if start is not None else st.position
        interp = Interpreter(position=self.start_position, wcs={"G54": self.machine.work_origin})
        lines = list(job.lines)
        self._texts = {pl.source: pl.text for pl in lines}
        self._program = program_blocks(((pl.source, pl.text) for pl in lines), self.rmap, interp,
                                       self.machine.kinematics.arc_tolerance, job.name)
        for b in self._program.blocks:
            if b.kind not in ("output",) and not self.machine.envelope.contains(b.end):
                where = ", ".join(self.machine.envelope.violations(b.end))
                raise EnvelopeError(f"{job.name}:{b.line}: move leaves the travel envelope ({where}, machine mm)",
                                    line=b.line)
        self._index_lines()
        self._job = job
        self._sent_lines = self._acked_lines = 0
        self._alarm = None
        self._t0, self._t1 = time.monotonic(), None
        return ModbusStreamer(self.link, self.rmap, self._program.blocks, on_progress=self._on_progress,
                              heartbeat_timeout=self.heartbeat_timeout)

    def _index_lines(self) -> None:
        """Blocks up to and including each program line (a line is done once its last block ran)."""
        assert self._program is not None
        counts: dict[int, int] = {}
        for b in self._program.blocks:
            counts[b.line] = counts.get(b.line, 0) + 1
        self._cum, total = [], 0
        for n in self._program.lines:
            total += counts.get(n, 0)
            self._cum.append(total)

    def start(self, job: Job, job_id: int | None = None) -> None:
        streamer = self._prepare(job)
        origin = streamer.begin(job_id or (int(time.time()) % 65535 + 1))
        self._save(origin, job.name)
        self._open(streamer, origin, f"streaming {job.name}: {len(streamer.blocks)} blocks")

    def resume_job(self, job: Job, last_executed_line: int,
                   start_position: tuple[float, float, float] | None = None) -> str:
        """Continue a job a dead process was streaming; ``last_executed_line``: the last source line the
        journal saw executed (0: none); ``start_position``: where the job started (machine mm; the
        interpreter needs it for incremental programs). Returns how it resumed: the controller's own
        counts win while it still has the job; the journal counts when it lost it (power cycle), and
        then the tool re-enters safely: up to safe Z, over to where block k starts, spindle as it was,
        down at the plunge feed."""
        if self.job_dir is None:
            raise ConfigError("resuming a Modbus job needs its job folder")
        origin = load_origin(self.job_dir)
        streamer = self._prepare(job, start_position)
        assert self._program is not None
        k = bisect.bisect_right(self._program.lines, last_executed_line)   # program lines done
        known = self._cum[k - 1] if k > 0 else 0
        origin, how = streamer.reattach(origin, known)
        st = streamer.last_status
        if how.startswith("controller lost") and st is not None:
            prelude = self._reentry(known, st.position)
            blocks = self._program.blocks[:known] + prelude + self._program.blocks[known:]
            self._program.blocks = streamer.blocks = blocks
            self._index_lines()
            how += f", re-entering through Z {prelude[0].z:.3f} at {self.machine.cutter.plunge_feed:g} mm/min"
        self._save(origin, job.name)
        self._open(streamer, origin, f"resumed {job.name}: {how}")
        # lines the controller already executed are not reported again
        done = st.executed - origin.exec0 if st else 0
        self._acked_lines = bisect.bisect_right(self._cum, done)
        self._sent_lines = self._acked_lines
        return how

    def _reentry(self, k: int, position: tuple[float, float, float]) -> list[MotionBlock]:
        """Blocks that bring the tool from ``position`` to where block ``k`` starts, from above (mm)."""
        assert self._program is not None
        blocks = self._program.blocks
        start = self.start_position
        for b in reversed(blocks[:k]):
            if b.kind in ("rapid", "line", "arc_cw", "arc_ccw", "dwell"):
                start = b.end
                break
        nxt = blocks[k] if k < len(blocks) else MotionBlock("rapid", *start)
        z_top = self.machine.envelope.z[1]
        z_safe = min(self.machine.work_origin[2] + self.machine.safe_z, z_top)
        z_up = min(max(position[2], z_safe, start[2]), z_top)
        out = [MotionBlock("rapid", position[0], position[1], z_up, line=nxt.line),
               MotionBlock("rapid", start[0], start[1], z_up, line=nxt.line)]
        state = next((b for b in reversed(blocks[:k]) if b.kind == "output"), None)
        if state is not None and "output" in self.rmap.kinds:
            out.append(MotionBlock("output", spindle=state.spindle, aux=state.aux, line=nxt.line))
        out.append(MotionBlock("line", start[0], start[1], start[2], self.machine.cutter.plunge_feed,
                               nxt.spindle, nxt.aux, nxt.line))
        return out

    def _save(self, origin: JobOrigin, name: str) -> None:
        if self.job_dir is not None:
            save_origin(self.job_dir, origin, name)

    def _open(self, streamer: ModbusStreamer, origin: JobOrigin, message: str) -> None:
        streamer.open_job(origin)
        self._streamer = streamer
        self._job_state = JOB_RUNNING
        self._message = message
        log.info("%s", message)

    def _end(self, state: str, message: str) -> None:
        self._job_state = state
        self._t1 = time.monotonic()
        self._message = message
        if self._job is not None and self._job.observer is not None:
            self._job.observer.on_end(state, message)
            self._flush_observer()

    def busy(self) -> bool:
        return self._job_state in (JOB_RUNNING, JOB_HOLD) or self._jog is not None

    @property
    def status(self) -> ControllerStatus | None:
        """The last status read (every read counts in ``status_count``)."""
        return self._status

    @status.setter
    def status(self, value: ControllerStatus | None) -> None:
        self._status = value
        self.status_count += 1

    def service(self, now: float) -> None:
        if self._jog is not None:
            self._service_jog()
            return
        s = self._streamer
        if s is None or self._job_state not in (JOB_RUNNING, JOB_HOLD):
            if now - self._last_poll >= self.poll_s and self._link_state == "connected":
                self._last_poll = now
                self.status = self._scratch().read_status()
            else:
                time.sleep(0.005)
            return
        deadline = time.monotonic() + self.slice_s
        try:
            while time.monotonic() < deadline:
                self._report_sent(s)
                end = s.step()
                if s.last_status is not None:
                    self.status = s.last_status
                if end is not None:
                    self._finish(end)
                    return
        except ControllerAlarm as err:
            self._end(JOB_ALARM, str(err))
        finally:
            self._flush_observer()

    def _report_sent(self, s: ModbusStreamer) -> None:
        """on_sent (write-ahead) for every line whose first block is in the next write."""
        obs = self._job.observer if self._job else None
        if self._program is None:
            return
        upto = min(len(s.blocks), s.next_i + self.rmap.blocks_per_write)
        lines = self._program.lines
        sent = self._sent_lines
        while self._sent_lines < len(lines):
            k = self._sent_lines
            first = self._cum[k - 1] if k else 0
            if first >= upto and not (s.next_i >= len(s.blocks)):
                break
            if obs is not None:
                obs.on_sent(ProgramLine(self._texts[lines[k]], lines[k]))
            self._sent_lines += 1
        if self._sent_lines != sent:
            self._flush_observer()   # write-ahead: the journal has the S records before the blocks go out

    def _flush_observer(self) -> None:
        obs = self._job.observer if self._job else None
        if obs is not None and hasattr(obs, "flush"):
            obs.flush()

    def _on_progress(self, p: StreamProgress) -> None:
        self.status = p.status
        if p.status.state == "hold" or p.status.state == "held":
            if self._job_state == JOB_RUNNING:
                self._job_state = JOB_HOLD
        elif self._job_state == JOB_HOLD:
            self._job_state = JOB_RUNNING
        obs = self._job.observer if self._job else None
        if self._program is None:
            return
        lines = self._program.lines
        while self._acked_lines < len(lines) and self._cum[self._acked_lines] <= p.executed \
                and self._acked_lines < self._sent_lines:
            n = lines[self._acked_lines]
            if obs is not None:
                obs.on_ack(ProgramLine(self._texts[n], n), True, None)
            self._acked_lines += 1
        now = time.monotonic()
        if obs is not None and now - self._last_pos > 0.2:
            self._last_pos = now
            line = lines[self._acked_lines - 1] if self._acked_lines else 0
            obs.on_position(line, p.status.position, STATE_NAMES.get(p.status.state, p.status.state))

    def _finish(self, end: str) -> None:
        s = self._streamer
        assert s is not None and s.report is not None
        r = s.report
        if end == "done":
            self._end(JOB_FINISHED, f"finished: {r.executed} blocks of {len(self._program.lines) if self._program else 0}"
                                    f" lines in {r.elapsed_s:.1f} s")
        elif end == "alarm":
            st = s.last_status
            code = st.alarm if st else 0
            names = {v: k for k, v in self.rmap.alarms.items()}
            self._alarm = AlarmInfo(code, names.get(code, "alarm"))
            self._end(JOB_ALARM, f"alarm {code} ({self._alarm.text}) at line {st.line if st else 0}")
        elif end == "frozen":
            st = s.last_status
            self._end(JOB_ERROR, f"controller heartbeat stuck at {st.heartbeat if st else '?'}: it answers but its "
                                 f"program is not running ({r.executed} of {r.total} blocks executed)")
        else:
            self._end(JOB_STOPPED, f"stopped after {r.executed} of {r.total} blocks")

    # --- intents ------------------------------------------------------------------------------

    def _direct(self, name: str) -> None:
        if self._link_state != "connected":
            raise LinkLost(f"{self.url}: link lost; re-arm first")
        self._scratch().command(name)

    def hold(self) -> None:
        if self._jog is not None:
            self._jog[0].hold()
        elif self._streamer is not None and self._job_state in (JOB_RUNNING, JOB_HOLD):
            self._streamer.hold()
        else:
            self._direct("hold")

    def resume(self) -> None:
        if self._streamer is not None and self._job_state in (JOB_RUNNING, JOB_HOLD):
            self._streamer.resume()
        else:
            self._direct("resume")

    def stop(self) -> None:
        if self._jog is not None:
            self._jog[0].stop()
        elif self._streamer is not None and self._job_state in (JOB_RUNNING, JOB_HOLD):
            self._streamer.stop()
        else:
            self._direct("stop")

    def reset(self) -> None:
        self.stop()
        self._direct("reset_alarm")

    def unlock(self) -> None:
        self._direct("reset_alarm")

    def jog(self, dx: float, dy: float, dz: float, feed: float) -> Future[str]:
        """A relative move of (dx, dy, dz) mm at ``feed`` mm/min, as a one-block job that :meth:`service`
        streams (hold, stop and jog cancel reach it meanwhile). The future answers with how it ended
        ("done", "stopped", "alarm") once the cutter is idle again."""
        if self._job_state in (JOB_RUNNING, JOB_HOLD) or self._jog is not None:
            raise DeviceError(f"{self.url}: cannot jog while a job or a jog runs")
        if feed <= 0:
            raise ConfigError(f"jog feed must be positive (mm/min), got {feed}")
        s = self._scratch()
        x, y, z = s.read_status().position
        target = (x + dx, y + dy, z + dz)
        if not self.machine.envelope.contains(target):
            where = ", ".join(self.machine.envelope.violations(target))
            raise EnvelopeError(f"{self.url}: jog refused: the target leaves the travel envelope ({where}, machine mm)")
        s.blocks = [MotionBlock("line", *target, feed, line=0)]
        s.open_job(s.begin(0))
        fut: Future[str] = Future()
        self._jog = (s, fut)
        return fut

    def _service_jog(self) -> None:
        assert self._jog is not None
        s, fut = self._jog
        deadline = time.monotonic() + self.slice_s
        try:
            while time.monotonic() < deadline:
                end = s.step()
                if s.last_status is not None:
                    self.status = s.last_status
                if end is not None:
                    self._jog = None
                    self._message = f"jog {end}"
                    fut.set_result(end)
                    return
        except CellError as err:
            self._jog = None
            fut.set_exception(err)
            raise

    def zero(self, axes: str = "XYZ") -> None:
        """Make the current position the G54 work zero of ``axes``. A Modbus cutter keeps no work
        offsets: the zero is the machine profile's ``[work] origin``, rewritten in its file."""
        st = self._scratch().read_status()
        self.status = st
        if st.state != "idle":
            raise DeviceError(f"{self.url}: zero needs the cutter idle; it is {STATE_NAMES.get(st.state, st.state)}")
        source = Path(self.machine.source)
        if not source.is_file():
            raise ConfigError(f"{self.url}: a Modbus cutter keeps no work offsets (the work zero is the machine "
                              f"profile's [work] origin): give the profile with --machine FILE to store it")
        origin = tuple(p if a in axes.upper() else o for a, p, o in zip("XYZ", st.position, self.machine.work_origin))
        store_work_origin(source, origin)  # type: ignore[arg-type]
        self.machine = replace(self.machine, work_origin=origin)  # type: ignore[arg-type]
        self._message = f"work zero {axes.upper()} set in {source}"

    def jog_cancel(self) -> None:
        if self._jog is not None:
            self._jog[0].stop()
        else:
            self._direct("stop")

    def override(self, kind: str, percent: int) -> None:
        raise DeviceError(f"{self.url}: the Modbus register map {self.rmap.name!r} has no {kind} override")

    def home(self) -> None:
        raise DeviceError(f"{self.url}: the Modbus register map {self.rmap.name!r} has no homing command")

    # --- snapshot -----------------------------------------------------------------------------

    def snapshot(self) -> MachineSnapshot:
        st, s = self.status, self._streamer
        total = len(self._program.lines) if self._program and self._job else 0
        wco = self.machine.work_origin
        mpos = st.position if st else None
        wpos = tuple(p - o for p, o in zip(mpos, wco)) if mpos else None
        line = self._program.lines[self._acked_lines - 1] if self._program and self._acked_lines else 0
        t_end = self._t1 if self._t1 is not None else time.monotonic()
        return MachineSnapshot(
            link=self._link_state, state=STATE_NAMES.get(st.state, st.state) if st else "Unknown",
            job=self._job_state, mpos=mpos, wpos=wpos, planner_free=st.free if st else None,  # type: ignore[arg-type]
            line=line, lines_total=total, lines_sent=self._sent_lines, lines_acked=self._acked_lines,
            progress=min(1.0, self._acked_lines / total) if total else 0.0,
            spindle=float(st.spindle) if st else None, last_alarm=self._alarm, message=self._message,
            version=self.rmap.name, elapsed_s=(t_end - self._t0) if self._job else 0.0,
            bytes_sent=s.writes if s else 0, status_count=self.status_count,
        )
