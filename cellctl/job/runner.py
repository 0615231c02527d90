"""Run one G-code program on one machine, either kind, through one code path: pre-flight, journal,
resume, check, report.

:func:`run_stream` is what ``cellctl stream`` is a face over, and what the cell's cut stage and the
terminal UI call. The steps, the same for a GRBL controller and a Modbus cutter:

1. validate the options and every program line (length, characters) before anything is opened;
2. connect; the controller must be Idle, not in Alarm (a resumed GRBL job first waits for the
   controller to finish what it had received);
3. ask the controller for its firmware, settings and work offsets; pre-flight the program against the
   travel envelope (machine mm) before the first byte is sent, and estimate its run time;
4. journal (``--journal DIR``): a write-ahead record of every line, so ``--resume`` continues after a
   crash. GRBL: the host plans the resume from the journal and the machine position
   (:mod:`cellctl.job.resume`); Modbus: the controller's own counters say where the job is;
5. check mode moves nothing. GRBL: the controller's ``$C``; Modbus: every line through the backend's
   translation, then a dry run on the Modbus cutter simulator started for the purpose (the
   controller has no check mode) -- ``StreamOutcome.check_kind`` and the report say which;
6. the report (JSON, the same keys for both kinds) is written whatever happens, an error before the
   first block included, with the error in ``failure``.

Times s, positions mm.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from cellctl.errors import (CellError, ConfigError, ControllerAlarm, DeviceError, EnvelopeError, GcodeError,
                            JournalError, LinkLost)
from cellctl.gcode import Interpreter
from cellctl.job.journal import JobJournal, JournalSummary, read_journal
from cellctl.job.report import base_report, preflight_dict, progress_line, snapshot_dict, write_report
from cellctl.job.resume import ResumePlan, plan_resume
from cellctl.machine.backend import MachineBackend, MachineInfo
from cellctl.machine.controller import MachineController
from cellctl.machine.preflight import FIRMWARE_LINE_RATE, PreflightReport, preflight
from cellctl.machine.snapshot import JOB_ENDED, JOB_FINISHED, JOB_LINK_LOST, Job, JobError, MachineSnapshot
from cellctl.profile import MachineProfile
from drivers.grbl.program import ProgramLine, count_program, program_checksum, read_program

Vec3 = tuple[float, float, float]
#: s a resumed GRBL controller may take to finish what it had received before the crash
SETTLE_S = 600.0
#: s between progress lines
PROGRESS_EVERY_S = 5.0


@dataclass(frozen=True)
class StreamOptions:
    """How to run the program. ``journal``: job folder (enables ``resume``); ``resume_from``: with
    ``resume``, restart at this source line (GRBL); ``report``: JSON file written whatever happens;
    ``quiet``: no progress lines; ``estimate``: pre-flight run-time estimate; ``echo``: where operator
    messages go (progress, warnings, check errors, the resume decision), default none."""

    check: bool = False
    journal: Path | None = None
    resume: bool = False
    resume_from: int | None = None
    report: Path | None = None
    quiet: bool = True
    estimate: bool = True
    echo: Callable[[str], None] | None = None


@dataclass(frozen=True)
class StreamOutcome:
    """A run that ended well: ``job_state`` finished; ``report`` the dict written to ``opts.report``."""

    job_state: str
    lines_acked: int
    lines_total: int
    duration_s: float
    report: dict[str, Any]
    check_kind: str | None = None      # "grbl $C" | "modbus simulator" when opts.check


def run_stream(program: Path, profile: MachineProfile, opts: StreamOptions, *,
               backend: MachineBackend | None = None, controller: MachineController | None = None,
               on_snapshot: Callable[[MachineSnapshot], None] | None = None) -> StreamOutcome:
    """Run ``program`` on the machine ``profile`` describes (or on ``backend`` / an open ``controller``).

    Returns the outcome once the job finished; raises the :class:`CellError` that ended it otherwise,
    after the report is written. ``on_snapshot`` is called with each snapshot while the job runs
    (about 4 Hz, on the caller's thread).
    """
    prog = Path(program)
    say = opts.echo or (lambda _text: None)
    report = base_report(prog, profile, opts)
    run = _Run(prog, profile, opts, say, report, on_snapshot)
    try:
        return run.go(backend, controller)
    except KeyboardInterrupt:
        run.interrupted()
        raise
    except CellError as err:
        report["failure"] = str(err)
        raise
    finally:
        run.close()
        write_report(opts.report, report)


class _Run:
    """One call of :func:`run_stream` (its state, so the steps can be small methods)."""

    def __init__(self, prog: Path, profile: MachineProfile, opts: StreamOptions, say: Callable[[str], None],
                 report: dict[str, Any], on_snapshot: Callable[[MachineSnapshot], None] | None) -> None:
        self.prog, self.profile, self.opts, self.say = prog, profile, opts, say
        self.report = report
        self.on_snapshot = on_snapshot
        self.ctl: MachineController | None = None
        self.own_ctl = False
        self.journal: JobJournal | None = None
        self.t0 = time.monotonic()
        self.dry_run: Any = None

    # ------------------------------------------------------------------ steps
    def go(self, backend: MachineBackend | None, controller: MachineController | None) -> StreamOutcome:
        opts, prog, report = self.opts, self.prog, self.report
        _check_options(prog, opts)
        checksum = program_checksum(prog)
        report["sha256"] = checksum
        total = count_program(prog)              # validates every line (length, characters) before connecting
        report["lines_total"] = total
        summary = self._summary(checksum) if opts.resume else None
        if backend is None and controller is None:
            from cellctl.machine.factory import open_backend

            backend = open_backend(self.profile)
        machine = controller.backend if controller is not None else backend
        assert machine is not None
        report.update(controller=machine.kind, port=machine.url, link=machine.url)
        if opts.check and machine.kind == "modbus":
            return self._modbus_check(machine, total)
        if opts.resume_from is not None and machine.resumes_itself:
            raise ConfigError(f"--resume-from does not apply to {machine.url}: the Modbus controller's own "
                              "counters say where the job is")
        ctl = self._controller(machine, controller)
        snap = self._settle(ctl, resume=opts.resume and not machine.resumes_itself)
        info: MachineInfo = ctl.submit(machine.machine_info).result(30)
        report["firmware"] = info.version
        prof = _with_settings(self.profile, info.settings)
        wcs, g92 = dict(info.wcs), info.g92
        mpos = snap.mpos or (0.0, 0.0, 0.0)
        plan: ResumePlan | None = None
        if summary is not None:
            hdr = summary.header
            wcs = {k: tuple(v) for k, v in hdr.get("wcs", wcs).items()}  # type: ignore[misc]
            g92 = tuple(hdr.get("g92", g92))  # type: ignore[assignment]
            if not machine.resumes_itself:
                plan = self._plan(summary, prof, mpos, wcs, g92)
        start = tuple(summary.header.get("start_position") or mpos) if summary is not None and plan is None \
            else mpos
        pre = self._preflight(prof, wcs, g92, start, plan)  # type: ignore[arg-type]
        # ------------------------------------------------------------ journal
        if opts.journal is not None:
            machine.set_job_dir(opts.journal)
            interp = plan.interpreter.copy() if plan else Interpreter(position=mpos, wcs=wcs)
            if plan is None:
                interp.g92 = g92
            header = {"program": str(prog.resolve()), "sha256": checksum, "lines_total": total, "wcs": wcs,
                      "check": bool(opts.check), "g92": g92, "start_position": mpos, "started": time.time(),
                      "port": machine.url, "controller": machine.kind}
            self.journal = JobJournal(opts.journal, header=None if summary else header,
                                      interpreter=None if summary and not plan else interp,
                                      append=summary is not None)
            if plan is not None:
                self.journal.on_resume(plan.start_line, {"reason": plan.reason, "prelude": list(plan.prelude),
                                                         "mpos": mpos})
        # ------------------------------------------------------------ stream
        if plan is not None:
            ctl.reset().result(10)        # clears a line cut mid-bytes; Idle: no alarm, position kept
            # wait for the banner: Grbl drops what arrives while it re-initialises
            ctl.wait(lambda s: not machine.reset_pending and s.state.startswith("Idle"), 15)
            lines: Any = _prelude_then(plan.prelude, _from_line(prog, plan.start_line))
            count = len(plan.prelude) + pre.lines_total
        else:
            lines, count = read_program(prog), total
        job = Job(lines=lines, total=count, name=prog.name, check=opts.check, observer=self.journal,
                  time_marks=pre.time_marks, estimate_s=pre.estimate_s)
        if opts.check:
            report["check_kind"] = "grbl $C"
        t_start = time.monotonic()
        if summary is not None and machine.resumes_itself:
            self._resume_on_controller(ctl, machine, job, summary)
        else:
            ctl.start(job).result(30)
        snap = self._watch(ctl)
        duration = time.monotonic() - t_start
        report.update(snapshot_dict(snap, duration), **machine.report_extras())
        self._verdict(snap)
        return StreamOutcome(snap.job, snap.lines_acked, snap.lines_total, round(duration, 3), report,
                             report["check_kind"])

    def _preflight(self, prof: MachineProfile, wcs: dict[str, Vec3], g92: Vec3, start: Vec3,
                   plan: ResumePlan | None = None) -> PreflightReport:
        """The envelope (machine mm) before the first byte; the run-time estimate; line-rate warnings."""
        prog = self.prog
        pre = preflight(_from_line(prog, plan.start_line) if plan else read_program(prog), prof.envelope,
                        prof.kinematics, wcs=wcs, g92=g92, start=start, estimate=self.opts.estimate,
                        interpreter=plan.interpreter.copy() if plan else None)
        self.report["preflight"] = preflight_dict(pre)
        for w in pre.warnings(FIRMWARE_LINE_RATE):
            self.say(f"warning: {w}")
        if not pre.ok:
            raise EnvelopeError(pre.envelope_message(str(prog)), line=pre.envelope[0].line)
        self.report["estimate_s"] = pre.estimate_s
        return pre

    def _summary(self, checksum: str) -> JournalSummary:
        assert self.opts.journal is not None
        summary = read_journal(self.opts.journal)
        if summary.header.get("sha256") != checksum:
            raise JournalError(f"{self.opts.journal}: journal is for another program (checksum differs from "
                               f"{self.prog})")
        if summary.header.get("check"):
            raise JournalError(f"{self.opts.journal}: journal of a --check run (nothing moved); stream the job afresh")
        return summary

    def _controller(self, backend: MachineBackend, controller: MachineController | None) -> MachineController:
        if controller is not None:
            self.ctl = controller
            if not controller.is_open:
                controller.open()
                self.own_ctl = True
            return controller
        sys.setswitchinterval(0.001)   # the reader and controller threads hand over within 1 ms (default 5 ms)
        self.ctl = MachineController(backend)
        self.own_ctl = True
        self.ctl.open()
        return self.ctl

    def _settle(self, ctl: MachineController, resume: bool) -> MachineSnapshot:
        """Before anything is sent: a resumed GRBL controller may still be running what it received."""
        snap = ctl.snapshot()
        if resume:
            deadline = time.monotonic() + SETTLE_S
            while snap.state.startswith(("Run", "Jog")) and time.monotonic() < deadline:
                time.sleep(0.1)
                snap = ctl.snapshot()
        snap = ctl.wait(lambda s: s.state != "Unknown", 10)
        url = ctl.backend.url
        if snap.state.startswith("Alarm"):
            raise ControllerAlarm(f"{url}: controller is in Alarm; unlock it with `cellctl machine unlock` (or "
                                  f"home it), then run again", code=snap.last_alarm.code if snap.last_alarm else None)
        if not snap.state.startswith("Idle") and not (self.opts.resume and ctl.backend.resumes_itself):
            raise DeviceError(f"{url}: controller is {snap.state}, not Idle; resume or reset it first")
        return snap

    def _plan(self, summary: JournalSummary, prof: MachineProfile, mpos: Vec3, wcs: dict, g92: Vec3) -> ResumePlan:
        hdr = summary.header
        plan = plan_resume(read_program(self.prog), summary, mpos, wcs=wcs, g92=g92,
                           start_position=tuple(hdr.get("start_position", (0, 0, 0))),  # type: ignore[arg-type]
                           safe_z=prof.safe_z, z_max=prof.envelope.z[1], plunge_feed=prof.cutter.plunge_feed,
                           arc_tolerance=prof.kinematics.arc_tolerance, resume_from=self.opts.resume_from)
        how = f"resuming at line {plan.start_line}: {plan.reason}{' (with re-entry moves)' if plan.reentry else ''}"
        self.say(how)
        self.report.update(resumed_from=plan.start_line, resume_reason=plan.reason, prelude=list(plan.prelude),
                           resume=how)
        return plan

    def _resume_on_controller(self, ctl: MachineController, machine: Any, job: Job, summary: JournalSummary) -> None:
        """Modbus: the controller's counters (or, when it lost the job, the journal) say where to go on."""
        journal = self.journal
        assert journal is not None
        start = summary.header.get("start_position")

        def resume() -> str:   # on the controller thread: the journal is written from there only
            how = machine.resume_job(job, summary.last_acked, tuple(start) if start else None)
            journal.on_resume(summary.last_acked + 1, {"reason": how})
            return how

        how = ctl.submit(resume).result(60)
        self.say(how)
        self.report.update(resume=how, resumed_from=summary.last_acked + 1, resume_reason=how)

    def _modbus_check(self, machine: Any, total: int) -> StreamOutcome:
        """Modbus --check: every line through the backend's translation (all errors listed), then a dry
        run of the job on a Modbus cutter simulator with the same register map, envelope and kinematics
        (the controller has no check mode). The machine itself is not opened."""
        from cellctl.machine.dryrun import modbus_dry_run

        self.report["check_kind"] = "modbus simulator"
        errors = machine.check_program(read_program(self.prog), self.prog.name)
        if errors:
            self.report["errors"] = [asdict(e) for e in errors]
            self._check_failed(errors)
        self.dry_run = modbus_dry_run(self.profile, machine.rmap)
        ctl = self.dry_run.controller
        self.ctl, self.own_ctl = ctl, False
        self.report["dry_run_link"] = self.dry_run.url
        info = ctl.backend.machine_info()
        snap = ctl.wait(lambda s: s.mpos is not None, 10)
        pre = self._preflight(self.profile, dict(info.wcs), info.g92, snap.mpos or (0.0, 0.0, 0.0))
        t_start = time.monotonic()
        ctl.start(Job(lines=read_program(self.prog), total=total, name=self.prog.name, time_marks=pre.time_marks,
                      estimate_s=pre.estimate_s)).result(60)
        snap = self._watch(ctl)
        duration = time.monotonic() - t_start
        self.report.update(snapshot_dict(snap, duration), **ctl.backend.report_extras())
        if snap.job != JOB_FINISHED:
            raise GcodeError(f"{self.prog}: dry run on the Modbus cutter simulator ended {snap.job}: {snap.message}",
                             line=snap.line or None)
        self.say(f"{self.prog}: check mode (Modbus cutter simulator): no errors in {snap.lines_acked} lines")
        return StreamOutcome(snap.job, snap.lines_acked, snap.lines_total, round(duration, 3), self.report,
                             "modbus simulator")

    def _watch(self, ctl: MachineController) -> MachineSnapshot:
        """Until the job ends: snapshots to ``on_snapshot`` (~4 Hz), a progress line every 5 s."""
        last_print = 0.0
        while True:
            try:
                snap = ctl.wait(lambda s: s.job in JOB_ENDED, 0.25)
                break
            except DeviceError:
                snap = ctl.snapshot()
            if self.on_snapshot is not None:
                self.on_snapshot(snap)
            now = time.monotonic()
            if not self.opts.quiet and now - last_print >= PROGRESS_EVERY_S:
                self.say(progress_line(snap))
                last_print = now
        if self.on_snapshot is not None:
            self.on_snapshot(snap)
        if not self.opts.quiet:
            self.say(progress_line(snap))
        return snap

    def _check_failed(self, errors: list[JobError] | tuple[JobError, ...]) -> None:
        for e in errors:
            self.say(f"{self.prog}:{e.line}: error:{e.code} {e.text}")
        raise GcodeError(f"{self.prog}: check mode found {len(errors)} error(s), first at line {errors[0].line}",
                         line=errors[0].line, code=errors[0].code)

    def _verdict(self, snap: MachineSnapshot) -> None:
        opts, prog = self.opts, self.prog
        if opts.check and snap.job == JOB_FINISHED:
            if snap.errors:
                self._check_failed(snap.errors)
            self.say(f"{prog}: check mode: no errors in {snap.lines_acked} lines")
            return
        if snap.job == JOB_FINISHED:
            return
        hint = f"; resume with --resume --journal {opts.journal}" if opts.journal else ""
        if snap.job == JOB_LINK_LOST:
            raise LinkLost(f"{snap.message} after line {snap.line} ({snap.lines_acked} lines acknowledged){hint}")
        if snap.last_alarm is not None:
            raise ControllerAlarm(f"ALARM:{snap.last_alarm.code} {snap.last_alarm.text} (job halted after line "
                                  f"{snap.line}){hint}", code=snap.last_alarm.code)
        if snap.errors:
            e = snap.errors[0]
            raise GcodeError(f"{prog}:{e.line}: controller answered error:{e.code} {e.text}; job halted",
                             line=e.line, code=e.code)
        raise DeviceError(f"job {snap.job}: {snap.message}{hint}")

    # --------------------------------------------------------------- endings
    def interrupted(self) -> None:
        """Ctrl-C: stop the machine (feed hold, flush), record how far it got."""
        ctl = self.ctl
        if ctl is not None:
            try:
                ctl.stop().result(5)
                snap = ctl.wait(lambda s: s.job in JOB_ENDED, 10)
                self.report.update(snapshot_dict(snap, time.monotonic() - self.t0))
            except CellError:
                pass
        self.report["job_state"] = "stopped"

    def close(self) -> None:
        """Controller first: its thread writes to the journal until it stops."""
        if self.ctl is not None and self.own_ctl:
            self.ctl.close()
        self.ctl = None if self.own_ctl else self.ctl
        if self.dry_run is not None:
            self.dry_run.close()
            self.dry_run = None
        if self.journal is not None:
            self.journal.close()
            self.journal = None


# ------------------------------------------------------------------------------------------
def _check_options(prog: Path, opts: StreamOptions) -> None:
    if not prog.is_file():
        raise ConfigError(f"{prog}: no such G-code file")
    if opts.resume and opts.journal is None:
        raise ConfigError("--resume needs --journal DIR")
    if opts.resume_from is not None and not opts.resume:
        raise ConfigError("--resume-from needs --resume")
    if opts.check and opts.resume:
        raise ConfigError("--check moves nothing: there is nothing to resume (drop --resume)")


def _with_settings(profile: MachineProfile, settings: dict[int, float]) -> MachineProfile:
    """Controller settings give the kinematics; the envelope too unless the profile came from a file."""
    if not settings:
        return profile
    merged = profile.with_grbl_settings(settings)
    if Path(profile.source).is_file():
        return replace(merged, envelope=profile.envelope)
    return merged


def _prelude_then(prelude: tuple[str, ...], rest: Iterator[ProgramLine]) -> Iterator[ProgramLine]:
    for text in prelude:
        yield ProgramLine(text.replace(" ", ""), 0)
    yield from rest


def _from_line(path: Path, start: int) -> Iterator[ProgramLine]:
    for pl in read_program(path):
        if pl.source >= start:
            yield pl


__all__ = ["StreamOptions", "StreamOutcome", "run_stream", "base_report", "write_report"]
