"""GRBL as a :class:`MachineBackend`: the link, the streamer, status polling, alarms and faults.

Policies (docs/grbl.md):
- character counting; ``$``/EEPROM lines send-response (:class:`Streamer`);
- status polled at ``poll_hz`` (<= 5 Hz); no reply within ``status_timeout`` s -> ``link lost``;
- first ``error:N`` (not in check mode): feed hold at once, then a soft reset once the hold has
  stopped the machine, which drops the lines already buffered; job state ``error``;
- ``ALARM:N`` halts the job (``alarm``), in words; an unexpected banner is a controller reset;
- EIO / vanished port: ``link lost``; nothing more is sent until :meth:`rearm`;
- the controller idle with lines unanswered for ``lost_ok_s`` s while the sender is blocked or
  done: the oldest line's ``ok`` was lost (reported; it executed).
"""

from __future__ import annotations

import logging
import re
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import asdict
from typing import Any

from cellctl.errors import ConfigError, DeviceError, DeviceTimeout, LinkLost
from cellctl.gcode import GRBL_ALARMS, GRBL_ERRORS
from cellctl.machine.backend import MachineBackend, MachineInfo
from cellctl.machine.overrides import OverrideStepper
from cellctl.machine.snapshot import (JOB_ALARM, JOB_ENDED, JOB_ERROR, JOB_FINISHED, JOB_HOLD, JOB_LINK_LOST,
                                      JOB_NONE, JOB_RUNNING, JOB_STOPPED, AlarmInfo, Job, JobError,
                                      MachineSnapshot)
from cellctl.machine.streamer import Streamer
from drivers.grbl.link import GrblLink
from drivers.grbl.responses import RT, Kind, Response
from drivers.grbl.status import StatusReport, parse_status

log = logging.getLogger("cellctl.machine.grbl")


def error_text(code: int | None) -> str:
    return GRBL_ERRORS.get(code or -1, "unknown error") if code is not None else "unknown error"


#: s from a hold/resume to the status query that confirms it
STATUS_AFTER_INTENT_S = 0.01
_DWELL = re.compile(r"G0*4(?![\d.])")


def _waits_while_idle(text: str) -> bool:
    """Lines Grbl answers only after a while with its state Idle/Home: a dwell (G4) or homing ($H)."""
    return text.startswith("$H") or bool(_DWELL.search(text))


def _flush(observer: object) -> None:
    """Observers without ``flush`` (an older or a UI-side observer) are fine."""
    fn = getattr(observer, "flush", None)
    if fn is not None:
        fn()


def alarm_text(code: int | None) -> str:
    return GRBL_ALARMS.get(code or -1, "unknown alarm") if code is not None else "unknown alarm"


class GrblMachine(MachineBackend):
    """One Grbl 1.1 controller reached by a port path or URL (or a link factory for tests)."""

    kind = "grbl"

    def __init__(self, url: str, baud: int = 115200, rx_size: int = 128, poll_hz: float = 5.0,
                 status_timeout: float = 3.0, lost_ok_s: float = 2.0, banner_wait: float = 0.3,
                 link_factory: Callable[[], GrblLink] | None = None, send_response: bool = False) -> None:
        if not 0 < poll_hz <= 5.0:
            raise ConfigError(f"status polling must be 0 < Hz <= 5, got {poll_hz}")
        self.url, self.baud, self.rx_size = url, baud, rx_size
        self.send_response = send_response
        self.poll_interval = 1.0 / poll_hz
        self.status_timeout = status_timeout
        self.lost_ok_s = lost_ok_s
        self.banner_wait = banner_wait
        self._factory = link_factory or (lambda: GrblLink.open(url, baud))
        self.link: GrblLink | None = None
        self.version = ""
        self.settings: dict[int, float] = {}
        self.status: StatusReport | None = None
        self.status_count = 0           # status reports received (a report newer than an event)
        self._link_state = "closed"
        self._job: Job | None = None
        self._streamer: Streamer | None = None
        self._job_state = JOB_NONE
        self._job_t0 = 0.0
        self._job_t1: float | None = None
        self._message = ""
        self._alarm: AlarmInfo | None = None
        self._alarms: list[AlarmInfo] = []
        self._errors: list[JobError] = []
        self._events: list[str] = []
        self._commands: deque[tuple[str, Callable[[Response], None] | None]] = deque()
        self._command_out: tuple[str, Callable[[Response], None] | None] | None = None
        self._expect_banner = 0
        self._flush_pending: str | None = None   # job state to enter once the hold has stopped motion
        self._last_poll = 0.0
        self._poll_out_since: float | None = None
        self._last_status_t = 0.0
        self._last_ack_t = 0.0
        self._idle_since: float | None = None
        self._idle_reports = 0          # consecutive Idle reports since the last ack
        self._leaving_check = False
        self._finishing = False
        self._ovr = OverrideStepper()
        self._status_due: float | None = None
        #: monotonic s: first program byte written / last program line answered (streaming interval)
        self.stream_t0: float | None = None
        self.stream_t1: float | None = None

    # ------------------------------------------------------------ connection
    def connect(self) -> None:
        """Open the link, take the banner if one comes, and make sure a controller answers ``?``."""
        self.link = self._factory()
        self._link_state = "connected"
        r = self.link.wait_for({Kind.BANNER}, self.banner_wait)
        if r is not None:
            self.version = r.text
        try:
            self.status = self.link.query_status(timeout=max(1.0, self.status_timeout))
        except DeviceTimeout:
            self.version = self.link.soft_reset(timeout=max(2.0, self.status_timeout))
            self.status = self.link.query_status(timeout=max(1.0, self.status_timeout))
        self._last_status_t = time.monotonic()

    def read_info(self) -> None:
        """``$I`` and ``$$`` (only while the controller is Idle or in Alarm)."""
        link = self._need_link()
        ver, _opt = link.build_info()
        if ver:
            self.version = ver.split(":")[0]
        self.settings = link.settings()

    def machine_info(self) -> MachineInfo:
        """``$I``, ``$$`` and ``$#``: firmware, settings and the work offsets (machine mm)."""
        self.read_info()
        link = self._need_link()
        offsets = link.offsets()
        if link.tracker.wco is None:     # WCO comes only every 10-30 reports: work it out from $G and $#
            wcs = next((w for w in link.parser_state().strip("[]").split() if w in offsets and w.startswith("G5")),
                       "G54")
            link.tracker.wco = tuple(a + b for a, b in zip(offsets.get(wcs, (0.0, 0.0, 0.0)),  # type: ignore[assignment]
                                                           offsets.get("G92", (0.0, 0.0, 0.0))))
        return MachineInfo(self.version, dict(self.settings), {k: v for k, v in offsets.items() if k.startswith("G5")},
                           offsets.get("G92", (0.0, 0.0, 0.0)))

    def report_extras(self) -> dict[str, Any]:
        return {"alarms": [asdict(a) for a in self._alarms], "events": list(self._events)}

    def _need_link(self) -> GrblLink:
        if self.link is None or self._link_state != "connected":
            raise LinkLost(f"{self.url}: link lost; re-arm before sending anything")
        return self.link

    def close(self) -> None:
        if self.link is not None:
            self.link.close()
        self._link_state = "closed"

    def rearm(self) -> None:
        if self.link is not None:
            self.link.close()
        self.link = None
        self._link_state = "closed"
        self._flush_pending = None
        self._commands.clear()
        self._command_out = None
        self.connect()
        self._message = "link re-armed"

    def on_link_lost(self, err: Exception) -> None:
        """Enter ``link lost``: halt the job; nothing more is sent until :meth:`rearm`."""
        if self._link_state == "link lost":
            return
        self._link_state = "link lost"
        self._message = f"link lost: {err}"
        self._events.append(self._message)
        log.warning("%s", self._message)
        if self._streamer is not None:
            self._streamer.halt("link lost")
        if self._job_state in (JOB_RUNNING, JOB_HOLD):
            self._end_job(JOB_LINK_LOST, self._message)
        self._fail_commands(str(err))

    # ------------------------------------------------------------------ jobs
    def start(self, job: Job) -> None:
        link = self._need_link()
        if self._job_state in (JOB_RUNNING, JOB_HOLD):
            raise DeviceError(f"{self.url}: a job is already running")
        if self.status is not None and self.status.state == "Alarm":
            raise DeviceError(f"{self.url}: controller is in Alarm; unlock ($X) or home ($H) first")
        self._job = job
        self._streamer = Streamer(job.lines, rx_size=self.rx_size, stop_on_error=not job.check,
                                  send_response=self.send_response)
        self._job_state = JOB_RUNNING
        self._job_t0 = time.monotonic()
        self._job_t1 = None
        self.stream_t0 = None
        self._errors, self._alarms, self._events = [], [], []
        self._alarm = None
        self._finishing = False
        self._leaving_check = False
        self._last_ack_t = self._job_t0
        self._message = f"streaming {job.name}"
        if job.check:
            link.command("$C")   # [MSG:Enabled] then ok
            self._message = f"checking {job.name} ($C)"

    def _end_job(self, state: str, message: str) -> None:
        self._job_state = state
        self._job_t1 = time.monotonic()
        self._message = message
        if self._job is not None and self._job.observer is not None:
            self._job.observer.on_end(state, message)

    def wake(self) -> None:
        link = self.link
        if link is not None:
            link.wake()

    def busy(self) -> bool:
        return self._job_state in (JOB_RUNNING, JOB_HOLD) or bool(self._commands) or self._command_out is not None

    # ----------------------------------------------------------- the loop
    def service(self, now: float) -> None:
        if self.link is None or self._link_state != "connected":
            time.sleep(0.02)
            return
        link = self.link
        s = self._streamer
        blocked = s is not None and self._job_state == JOB_RUNNING and s.next_line() is None
        r = link.get(0.01 if blocked or self._job_state != JOB_RUNNING else 0.0, wakeable=True)
        while r is not None:
            self._handle(r, now)
            r = link.get(0.0)
        self._send_lines()
        self._send_command()
        self._drive_overrides(now)
        self._poll(now)
        self._check_progress(now)
        if self._job is not None and self._job.observer is not None:
            _flush(self._job.observer)

    def _send_lines(self) -> None:
        s, link = self._streamer, self.link
        if (s is None or link is None or self._job_state != JOB_RUNNING or self._flush_pending
                or self._expect_banner > 0):    # Grbl drops bytes that arrive while it re-initialises
            return
        obs = self._job.observer if self._job else None
        burst: list[str] = []
        while True:
            line = s.next_line()
            if line is None:
                break
            if line.text.startswith("$") and not line.text.startswith("$J=") and self._idle_reports < 1:
                break     # '$' commands need an Idle controller (error:8): wait for the planner to drain
            if obs is not None:
                obs.on_sent(line)
            burst.append(line.text)
            s.mark_sent(line)
        if burst:
            if obs is not None:
                _flush(obs)             # write-ahead: the journal has the S records before the wire has the bytes
            link.send_lines(burst)      # one write: fewer syscalls; never more than the RX window
            if self.stream_t0 is None:
                self.stream_t0 = time.monotonic()

    def _send_command(self) -> None:
        if self._command_out is not None or not self._commands or self.link is None:
            return
        if self._streamer is not None and not self._streamer.window.is_empty():
            return
        self._command_out = self._commands.popleft()
        self.link.send_line(self._command_out[0])

    def _poll(self, now: float) -> None:
        assert self.link is not None
        due = self._status_due is not None and now >= self._status_due
        if due or now - self._last_poll >= self.poll_interval:
            self._status_due = None
            self.link.send_realtime(RT.STATUS)
            self._last_poll = now
            if self._poll_out_since is None:
                self._poll_out_since = now
        quiet = self.status is not None and self.status.state in ("Home", "Alarm")
        if self._poll_out_since is not None and now - self._poll_out_since > self.status_timeout and not quiet:
            raise LinkLost(f"{self.url}: no status reply within {self.status_timeout:g} s")

    def _handle(self, r: Response, now: float) -> None:
        if r.kind is Kind.STATUS:
            self._on_status(parse_status(r.text), now)
        elif r.kind in (Kind.OK, Kind.ERROR):
            self._on_ack(r, now)
        elif r.kind is Kind.ALARM:
            self._on_alarm(r.code)
        elif r.kind is Kind.BANNER:
            self.version = r.text
            if self.link is not None:
                self.link.tracker.reset()
            if self._expect_banner > 0:
                self._expect_banner -= 1
            else:
                self._on_unexpected_reset()
        elif r.kind is Kind.MSG:
            self._events.append(f"controller: {r.text}")
            if self._job_state not in JOB_ENDED:     # keep the words of how a job ended
                self._message = r.text
            log.info("controller: %s", r.text)

    def _on_status(self, rep: StatusReport, now: float) -> None:
        assert self.link is not None
        self.status = self.link.tracker.update(rep)
        self.status_count += 1
        if self._poll_out_since is not None and now - self._poll_out_since > max(1.0, 3 * self.poll_interval):
            msg = f"controller silent for {now - self._poll_out_since:.1f} s (no status reply; stalled?)"
            self._events.append(msg)
            log.warning("%s", msg)
        self._poll_out_since = None
        self._last_status_t = now
        if self.status.overrides is not None:
            self._ovr.sync(self.status.overrides, now)
        if self._job is not None and self._job.observer is not None and self.status.mpos is not None \
                and self._job_state in (JOB_RUNNING, JOB_HOLD):
            line = self._streamer.last_acked.source if self._streamer and self._streamer.last_acked else 0
            self._job.observer.on_position(line, self.status.mpos, self.status.full_state)
        st = self.status.state
        if self._job_state == JOB_RUNNING and st == "Hold":
            self._job_state = JOB_HOLD
        elif self._job_state == JOB_HOLD and st in ("Run", "Idle") and not self._flush_pending:
            self._job_state = JOB_RUNNING
        if self._flush_pending and (self.status.full_state == "Hold:0" or st in ("Idle", "Check")):
            self._reset_and_flush(self._flush_pending)
        self._idle_since = (self._idle_since or now) if st in ("Idle", "Check") else None
        self._idle_reports = self._idle_reports + 1 if st in ("Idle", "Check") else 0

    def _on_ack(self, r: Response, now: float) -> None:
        ok = r.kind is Kind.OK
        s = self._streamer
        if s is not None and not s.window.is_empty():
            ack = s.on_response(ok, r.code)
            self._last_ack_t = now
            self.stream_t1 = time.monotonic()
            self._idle_reports = 0
            if self._job is not None and self._job.observer is not None:
                self._job.observer.on_ack(ack.line, ok, r.code)
            if not ok:
                err = JobError(ack.line.source, int(r.code or 0), error_text(r.code))
                self._errors.append(err)
                msg = f"error:{err.code} on line {err.line}: {err.text}"
                self._events.append(msg)
                if not s.stop_on_error:
                    return
                self._message = msg
                if self._job_state in (JOB_RUNNING, JOB_HOLD):
                    self._stop_motion(JOB_ERROR)
            return
        if self._command_out is not None:
            _text, done = self._command_out
            self._command_out = None
            if not ok:
                self._message = f"{_text}: error:{r.code} {error_text(r.code)}"
            if done is not None:
                done(r)
            return
        if self._leaving_check and ok:
            return
        self._events.append(f"unexpected {r.raw}")
        log.warning("unexpected response %r with nothing in flight", r.raw)

    def _on_alarm(self, code: int | None) -> None:
        info = AlarmInfo(int(code or 0), alarm_text(code))
        self._alarm = info
        self._alarms.append(info)
        msg = f"ALARM:{info.code}: {info.text}"
        self._message = msg
        self._events.append(msg)
        log.warning("%s", msg)
        if self._streamer is not None:
            self._streamer.halt(msg)
            self._streamer.flush_after_reset()
        self._flush_pending = None
        if self._job_state in (JOB_RUNNING, JOB_HOLD):
            self._end_job(JOB_ALARM, msg)
        self._fail_commands(msg)

    def _on_unexpected_reset(self) -> None:
        msg = "controller reset (banner received mid-job); buffered lines were lost"
        self._events.append(msg)
        if self._streamer is not None:
            self._streamer.halt(msg)
            self._streamer.flush_after_reset()
        if self._job_state in (JOB_RUNNING, JOB_HOLD):
            self._end_job(JOB_ALARM if self._alarm else JOB_ERROR, msg if not self._alarm else
                          f"{self._message}; {msg}")
        self._fail_commands(msg)

    def _fail_commands(self, why: str) -> None:
        pending = ([self._command_out] if self._command_out else []) + list(self._commands)
        self._command_out = None
        self._commands.clear()
        for text, done in pending:
            if done is not None:
                done(Response(Kind.ERROR, f"failed: {why}", code=None, text=why))

    def _stop_motion(self, end_state: str) -> None:
        """Feed hold now; once stopped, soft-reset to drop whatever is buffered."""
        assert self.link is not None
        if self._streamer is not None:
            self._streamer.halt(end_state)
        self.link.send_realtime(RT.HOLD)
        self._flush_pending = end_state
        self._ask_status_now()

    def _reset_and_flush(self, end_state: str) -> None:
        assert self.link is not None
        self._flush_pending = None
        self._expect_banner += 1
        self.link.send_realtime(RT.RESET)
        if self._streamer is not None:
            self._streamer.flush_after_reset()
        if self._job_state in (JOB_RUNNING, JOB_HOLD):
            self._end_job(end_state, self._message if end_state == JOB_ERROR else "stopped by the operator")

    def _check_progress(self, now: float) -> None:
        s = self._streamer
        if s is None or self._job_state not in (JOB_RUNNING, JOB_HOLD) or self._flush_pending:
            return
        st = self.status.state if self.status else ""
        if s.done:
            if self._job is not None and self._job.check and not self._leaving_check:
                self._leaving_check = True
                self._expect_banner += 1
                self._command_out = ("$C", lambda _r: None)
                assert self.link is not None
                self.link.send_line("$C")   # leaving check mode soft-resets the controller
                return
            if self._leaving_check:
                if self._command_out is None and self._expect_banner == 0:
                    self._finish()
                return
            if st == "Idle" and self._idle_reports >= 2:   # two Idle reports after the last ok
                self._finish()
            return
        # lost ok: controller idle, sender blocked or done, nothing answered for a while
        oldest = s.window.oldest()
        if (oldest is not None and self._idle_reports >= 2 and s.next_line() is None
                and now - self._last_ack_t >= self.lost_ok_s and not _waits_while_idle(oldest.text)):
            # >= 2 Idle reports *received* since the last answer: the controller is alive and idle
            ack = s.recover_lost_ack()
            if ack is not None:
                msg = (f"no ok for line {ack.line.source} (controller idle, nothing answered for "
                       f"{now - self._last_ack_t:.1f} s): ok lost")
                self._events.append(msg)
                log.warning("%s", msg)
                self._last_ack_t = now
                self._idle_reports = 0
                if self._job is not None and self._job.observer is not None:
                    self._job.observer.on_ack(ack.line, True, None)

    def _finish(self) -> None:
        s = self._streamer
        assert s is not None
        if self._errors:
            self._end_job(JOB_FINISHED, f"check finished: {len(self._errors)} error(s)")
        else:
            lost = f", {len(s.lost_acks)} ok(s) lost" if s.lost_acks else ""
            self._end_job(JOB_FINISHED, f"finished: {s.acked + len(s.lost_acks)} lines{lost}")

    # -------------------------------------------------------------- intents
    def _ask_status_now(self) -> None:
        """One status query shortly after an operator intent; the 5 Hz schedule restarts from there.

        Grbl reports a pending ``?`` before it acts on a ``!`` taken in the same pass
        (protocol_exec_rt_system), so the query goes ``STATUS_AFTER_INTENT_S`` later.
        """
        self._status_due = time.monotonic() + STATUS_AFTER_INTENT_S

    def hold(self) -> None:
        self._need_link().send_realtime(RT.HOLD)
        self._ask_status_now()

    def resume(self) -> None:
        self._need_link().send_realtime(RT.RESUME)
        self._ask_status_now()

    def stop(self) -> None:
        self._need_link()
        if self._job_state in (JOB_RUNNING, JOB_HOLD):
            self._message = "stopping"
            self._stop_motion(JOB_STOPPED)
        else:
            self.reset()

    def reset(self) -> None:
        link = self._need_link()
        self._expect_banner += 1
        link.send_realtime(RT.RESET)
        if self._streamer is not None:
            self._streamer.halt("reset by the operator")
            self._streamer.flush_after_reset()
        if self._job_state in (JOB_RUNNING, JOB_HOLD):
            self._end_job(JOB_STOPPED, "soft reset by the operator")
        self._fail_commands("soft reset")

    def command(self, text: str, done: Callable[[Response], None] | None = None) -> Future[Response]:
        """Queue a send-response command (``$X``, ``$H``, ``$J=...``, ``G10...``) while no job streams.

        The future (and ``done``) get the controller's answer: ``ok``, ``error:N``, or an error
        response naming why it never came (alarm, reset, link lost)."""
        self._need_link()
        if self._job_state in (JOB_RUNNING, JOB_HOLD):
            raise DeviceError(f"{self.url}: {text!r} refused while a job runs")
        fut: Future[Response] = Future()

        def answered(r: Response) -> None:
            if done is not None:
                done(r)
            fut.set_result(r)
        self._commands.append((text, answered))
        return fut

    def jog(self, dx: float, dy: float, dz: float, feed: float, done: Callable[[Response], None] | None = None
            ) -> Future[Response] | None:
        """``$J=G91G21...``: the future answers when Grbl has accepted the jog (it then moves)."""
        if feed <= 0:
            raise ConfigError(f"jog feed must be positive (mm/min), got {feed}")
        words = "".join(f"{a}{v:.3f}" for a, v in zip("XYZ", (dx, dy, dz)) if v)
        if not words:
            return None
        return self.command(f"$J=G91G21{words}F{feed:.0f}", done)

    def zero(self, axes: str = "XYZ") -> Future[Response]:
        """``G10 L20 P1``: the G54 work zero of ``axes`` here (Grbl stores it in EEPROM)."""
        return self.command("G10L20P1" + "".join(f"{a}0" for a in axes.upper()))

    def jog_cancel(self) -> None:
        self._need_link().send_realtime(RT.JOG_CANCEL)

    def override(self, kind: str, percent: int) -> None:
        """Aim the ``feed``/``rapid``/``spindle`` override at ``percent`` (%); :meth:`service` sends the steps."""
        self._need_link()
        try:
            self._ovr.aim(kind, percent)
        except ValueError as err:
            raise ConfigError(str(err)) from err
        self._drive_overrides(time.monotonic())

    def _drive_overrides(self, now: float) -> None:
        step = self._ovr.next_byte(now) if self.link is not None else None
        if step is not None:
            assert self.link is not None
            self.link.send_realtime(step)

    def unlock(self, done: Callable[[Response], None] | None = None) -> Future[Response]:
        self._alarm = None
        return self.command("$X", done)

    def home(self, done: Callable[[Response], None] | None = None) -> Future[Response]:
        return self.command("$H", done)

    # ------------------------------------------------------------- snapshot
    def snapshot(self) -> MachineSnapshot:
        s, st = self._streamer, self.status
        total = self._job.total if self._job else 0
        acked = (s.acked + len(s.lost_acks)) if s else 0
        program_acked = s.last_acked.source if s and s.last_acked else 0
        t_end = self._job_t1 if self._job_t1 is not None else time.monotonic()
        progress = min(1.0, acked / total) if total else 0.0
        return MachineSnapshot(
            link=self._link_state,
            state=st.full_state if st else "Unknown",
            job=self._job_state,
            mpos=st.mpos if st else None,
            wpos=st.wpos if st else None,
            planner_free=st.planner_free if st else None,
            rx_free=st.rx_free if st else None,
            window_used=s.window.used if s else 0,
            line=program_acked,
            lines_total=total,
            lines_sent=s.sent if s else 0,
            lines_acked=acked,
            bytes_sent=s.bytes_sent if s else 0,
            progress=progress,
            eta_s=self._eta(program_acked),
            feed=st.feed if st else None,
            spindle=st.spindle if st else None,
            overrides=st.overrides if st and st.overrides else (100, 100, 100),
            last_alarm=self._alarm,
            errors=tuple(self._errors),
            message=self._message,
            version=self.version,
            elapsed_s=(t_end - self._job_t0) if self._job else 0.0,
            status_count=self.status_count,
        )

    def _eta(self, line: int) -> float | None:
        job = self._job
        if job is None or job.estimate_s is None or self._job_state in JOB_ENDED:
            return None if job is None or self._job_state not in JOB_ENDED else 0.0
        prev_line, prev_t = 0, 0.0
        done_s = job.estimate_s
        for mark_line, t in job.time_marks:   # interpolate linearly between (line, s) marks
            if mark_line > line:
                done_s = prev_t + (t - prev_t) * (line - prev_line) / (mark_line - prev_line)
                break
            prev_line, prev_t = mark_line, t
        return max(0.0, job.estimate_s - done_s)

    @property
    def reset_pending(self) -> bool:
        """A soft reset was sent and its banner has not arrived yet (send nothing meanwhile)."""
        return self._expect_banner > 0

    @property
    def events(self) -> list[str]:
        return list(self._events)

    @property
    def alarms(self) -> list[AlarmInfo]:
        return list(self._alarms)


__all__ = ["GrblMachine", "error_text", "alarm_text"]
