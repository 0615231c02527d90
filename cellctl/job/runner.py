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
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from cellctl.errors import CellError, ConfigError, ControllerAlarm, DeviceError, EnvelopeError, GcodeError
from cellctl.gcode import Interpreter
from cellctl.job.continuation import from_line, journal_for, plan_from_journal, prelude_then, resume_on_controller
from cellctl.job.journal import JobJournal, JournalSummary
from cellctl.job.options import StreamOptions, check_options
from cellctl.job.outcome import StreamOutcome, check_failed, verdict, watch
from cellctl.job.report import base_report, preflight_dict, snapshot_dict, write_report
from cellctl.job.resume import ResumePlan
from cellctl.machine.backend import MachineBackend, MachineInfo
from cellctl.machine.controller import MachineController
from cellctl.machine.preflight import FIRMWARE_LINE_RATE, PreflightReport, preflight
from cellctl.machine.snapshot import JOB_ENDED, JOB_FINISHED, Job, MachineSnapshot
from cellctl.profile import MachineProfile
from drivers.grbl.program import count_program, program_checksum, read_program

Vec3 = tuple[float, float, float]
#: s a resumed GRBL controller may take to finish what it had received before the crash
SETTLE_S = 600.0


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
        check_options(prog, opts)
        checksum = program_checksum(prog)
        report["sha256"] = checksum
        total = count_program(prog)              # validates every line (length, characters) before connecting
        report["lines_total"] = total
        summary: JournalSummary | None = None
        if opts.resume:
            assert opts.journal is not None      # check_options
            summary = journal_for(opts.journal, prog, checksum)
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
            lines: Any = prelude_then(plan.prelude, from_line(prog, plan.start_line))
            count = len(plan.prelude) + pre.lines_total
        else:
            lines, count = read_program(prog), total
        job = Job(lines=lines, total=count, name=prog.name, check=opts.check, observer=self.journal,
                  time_marks=pre.time_marks, estimate_s=pre.estimate_s)
        if opts.check:
            report["check_kind"] = "grbl $C"

        def begin() -> None:
            if summary is not None and machine.resumes_itself:   # Modbus: the controller knows where it was
                assert self.journal is not None
                how = resume_on_controller(ctl, machine, job, summary, self.journal)
                self._resumed(how, summary.last_acked + 1, how)
            else:
                ctl.start(job).result(30)

        snap, duration = self._run_job(ctl, begin)
        verdict(snap, opts, prog, self.say)
        return StreamOutcome.of(snap, duration, report, report["check_kind"])

    def _preflight(self, prof: MachineProfile, wcs: dict[str, Vec3], g92: Vec3, start: Vec3,
                   plan: ResumePlan | None = None) -> PreflightReport:
        """The envelope (machine mm) before the first byte; the run-time estimate; line-rate warnings."""
        prog = self.prog
        pre = preflight(from_line(prog, plan.start_line) if plan else read_program(prog), prof.envelope,
                        prof.kinematics, wcs=wcs, g92=g92, start=start, estimate=self.opts.estimate,
                        interpreter=plan.interpreter.copy() if plan else None)
        self.report["preflight"] = preflight_dict(pre)
        for w in pre.warnings(FIRMWARE_LINE_RATE):
            self.say(f"warning: {w}")
        if not pre.ok:
            raise EnvelopeError(pre.envelope_message(str(prog)), line=pre.envelope[0].line)
        self.report["estimate_s"] = pre.estimate_s
        return pre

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
        plan, how = plan_from_journal(self.prog, summary, prof, mpos, wcs, g92, self.opts.resume_from)
        self._resumed(how, plan.start_line, plan.reason, prelude=list(plan.prelude))
        return plan

    def _resumed(self, how: str, line: int, reason: str, **extra: Any) -> None:
        """The resume decision, to the operator and into the report (resumed at source ``line``)."""
        self.say(how)
        self.report.update(resume=how, resumed_from=line, resume_reason=reason, **extra)

    def _modbus_check(self, machine: Any, total: int) -> StreamOutcome:
        """Modbus --check: every line through the backend's translation (all errors listed), then a dry
        run of the job on a Modbus cutter simulator with the same register map, envelope and kinematics
        (the controller has no check mode). The machine itself is not opened."""
        from cellctl.machine.dryrun import modbus_dry_run

        self.report["check_kind"] = "modbus simulator"
        errors = machine.check_program(read_program(self.prog), self.prog.name)
        if errors:
            self.report["errors"] = [asdict(e) for e in errors]
            check_failed(self.prog, errors, self.say)
        self.dry_run = modbus_dry_run(self.profile, machine.rmap)
        ctl = self.dry_run.controller
        self.ctl, self.own_ctl = ctl, False
        self.report["dry_run_link"] = self.dry_run.url
        info = ctl.backend.machine_info()
        snap = ctl.wait(lambda s: s.mpos is not None, 10)
        pre = self._preflight(self.profile, dict(info.wcs), info.g92, snap.mpos or (0.0, 0.0, 0.0))
        job = Job(lines=read_program(self.prog), total=total, name=self.prog.name, time_marks=pre.time_marks,
                  estimate_s=pre.estimate_s)
        snap, duration = self._run_job(ctl, lambda: ctl.start(job).result(60))
        if snap.job != JOB_FINISHED:
            raise GcodeError(f"{self.prog}: dry run on the Modbus cutter simulator ended {snap.job}: {snap.message}",
                             line=snap.line or None)
        self.say(f"{self.prog}: check mode (Modbus cutter simulator): no errors in {snap.lines_acked} lines")
        return StreamOutcome.of(snap, duration, self.report, "modbus simulator")

    def _run_job(self, ctl: MachineController, start: Callable[[], object]) -> tuple[MachineSnapshot, float]:
        """``start`` the job and follow it to its end (:func:`~cellctl.job.outcome.watch`); the report gets
        its figures. Returns the final snapshot and the time it took (s)."""
        t_start = time.monotonic()
        start()
        snap = watch(ctl, self.on_snapshot, self.opts.quiet, self.say)
        duration = time.monotonic() - t_start
        self.report.update(snapshot_dict(snap, duration), **ctl.backend.report_extras())
        return snap, duration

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


def _with_settings(profile: MachineProfile, settings: dict[int, float]) -> MachineProfile:
    """Controller settings give the kinematics; the envelope too unless the profile came from a file."""
    if not settings:
        return profile
    merged = profile.with_grbl_settings(settings)
    if Path(profile.source).is_file():
        return replace(merged, envelope=profile.envelope)
    return merged


__all__ = ["StreamOptions", "StreamOutcome", "run_stream", "base_report", "write_report"]
