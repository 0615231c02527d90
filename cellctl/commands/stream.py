"""``cellctl stream FILE --port PORT``: pre-flight, then stream a G-code program to a GRBL controller.

Progress (lines, percent, ETA from the planner-based estimate) goes to stderr; the report JSON
and the journal stay intact whatever happens. ``--check`` runs the program in ``$C`` check mode
and lists every error with its line; ``--resume`` continues a journalled job after a crash.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

from cellctl.errors import (CellError, ConfigError, ControllerAlarm, DeviceError, EnvelopeError, GcodeError,
                            JournalError, LinkLost)
from cellctl.fsio import atomic_write_text
from cellctl.gcode import Interpreter
from cellctl.job.journal import JobJournal, read_journal
from cellctl.job.resume import ResumePlan, plan_resume
from cellctl.machine import MachineBackend
from cellctl.machine import JOB_ENDED, JOB_FINISHED, JOB_LINK_LOST, Job, MachineController, MachineSnapshot
from cellctl.machine.grbl import GrblMachine
from cellctl.machine.preflight import FIRMWARE_LINE_RATE, PreflightReport, preflight
from cellctl.profile import MachineProfile, load_profile
from drivers.grbl.program import ProgramLine, count_program, program_checksum, read_program

log = logging.getLogger("cellctl.stream")
Vec3 = tuple[float, float, float]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("stream", help="stream a G-code program to a GRBL controller",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("file", help="G-code program")
    p.add_argument("--port", help="device path, pty path or pyserial URL (default: the machine profile's)")
    p.add_argument("--baud", type=int, help="baud rate (default: the machine profile's)")
    p.add_argument("--machine", help="machine profile TOML (travel envelope, safe Z); default: the controller's "
                                     "$130-$132 and the built-in profile")
    p.add_argument("--check", action="store_true", help="run in $C check mode and list every error")
    p.add_argument("--journal", metavar="DIR", help="job journal folder (enables --resume)")
    p.add_argument("--resume", action="store_true", help="resume the job journalled in --journal DIR")
    p.add_argument("--resume-from", type=int, metavar="LINE", help="with --resume: restart at this source line")
    p.add_argument("--report", metavar="FILE.json", help="write the run report here")
    p.add_argument("--rx-size", type=int, help="controller RX buffer, bytes (128 Grbl, 1024 grblHAL)")
    p.add_argument("--status-timeout", type=float, default=3.0, help="s without a status reply = link lost")
    p.add_argument("--no-estimate", action="store_true", help="skip the run-time estimate (faster pre-flight)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    from drivers.modbus.job import add_arguments as add_modbus_arguments

    add_modbus_arguments(p)   # --modbus URL, --profile REGMAP.toml: the same job to a Modbus cutter
    p.set_defaults(func=run)


# ------------------------------------------------------------------------------------------
def _progress(snap: MachineSnapshot, tty: bool) -> str:
    pct = 100.0 * snap.progress
    width = 30
    fill = int(width * snap.progress)
    eta = "--:--" if snap.eta_s is None else time.strftime("%H:%M:%S", time.gmtime(snap.eta_s))
    bar = "#" * fill + "-" * (width - fill) if tty else ""
    return (f"[{bar}] " if tty else "") + (f"{pct:5.1f}%  {snap.lines_acked}/{snap.lines_total} lines  "
                                           f"ETA {eta}  {snap.state}")


def _env_and_kin(profile: MachineProfile, settings: dict[int, float], explicit: bool) -> MachineProfile:
    """Controller settings give the kinematics; the envelope comes from --machine when given."""
    if not settings:
        return profile
    merged = profile.with_grbl_settings(settings)
    if explicit:
        return MachineProfile(**{**merged.__dict__, "envelope": profile.envelope})
    return merged


def _prelude_then(prelude: tuple[str, ...], rest: Iterator[ProgramLine]) -> Iterator[ProgramLine]:
    for text in prelude:
        yield ProgramLine(text.replace(" ", ""), 0)
    yield from rest


def _from_line(path: str, start: int) -> Iterator[ProgramLine]:
    for pl in read_program(path):
        if pl.source >= start:
            yield pl


def _report(path: str | None, data: dict[str, Any]) -> None:
    if path:
        atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def _with_vfd(machine: GrblMachine, profile_path: str | None) -> MachineBackend:
    """The GRBL machine, gated by a Modbus VFD when the machine profile's ``[spindle]`` names one:
    M3/M4/M5 and S then drive the VFD and the stream waits until the spindle is at speed."""
    if profile_path is None:
        return machine
    from drivers.modbus import ModbusLink, VfdSpindle, load_vfd_config
    from drivers.modbus.spindle_gate import VfdGatedMachine

    cfg = load_vfd_config(profile_path)
    if cfg is None:
        return machine
    return VfdGatedMachine(machine, VfdSpindle(ModbusLink(cfg.url), cfg))


def run(args: argparse.Namespace) -> int:
    if args.modbus:
        from drivers.modbus.job import stream_modbus_file

        if args.port or args.check or args.resume_from:
            raise ConfigError("--modbus streams to a Modbus cutter: --port, --check and --resume-from are GRBL options")
        return stream_modbus_file(args.file, args.modbus, args.profile, args.machine, args.journal, args.resume,
                                  args.report, args.quiet)
    prog = Path(args.file)
    if not prog.is_file():
        raise ConfigError(f"{prog}: no such G-code file")
    if args.resume and not args.journal:
        raise ConfigError("--resume needs --journal DIR")
    if args.resume_from and not args.resume:
        raise ConfigError("--resume-from needs --resume")
    if args.check and args.resume:
        raise ConfigError("--check moves nothing: there is nothing to resume (drop --resume)")
    profile = load_profile(args.machine)
    port = args.port or profile.port
    baud = args.baud or profile.baud
    rx = args.rx_size or profile.rx_buffer
    checksum = program_checksum(prog)
    total = count_program(prog)            # validates every line (length, characters) before connecting
    summary = None
    if args.resume:
        summary = read_journal(args.journal)
        if summary.header.get("sha256") != checksum:
            raise JournalError(f"{args.journal}: journal is for another program (checksum differs from {prog})")
        if summary.header.get("check"):
            raise JournalError(f"{args.journal}: journal of a --check run (nothing moved); stream the job afresh")

    sys.setswitchinterval(0.001)   # the reader and controller threads hand over within 1 ms (default 5 ms)
    machine = GrblMachine(port, baud, rx_size=rx, status_timeout=args.status_timeout)
    ctl = MachineController(_with_vfd(machine, args.machine))
    t0 = time.monotonic()
    ctl.open()
    report: dict[str, Any] = {"program": str(prog), "sha256": checksum, "port": port, "lines_total": total,
                              "check": bool(args.check), "lines_acked": 0, "lines_sent": 0, "errors": [],
                              "alarms": [], "duration_s": 0.0, "bytes_sent": 0, "mean_lines_per_s": 0.0}
    journal: JobJournal | None = None
    try:
        snap = _wait_settled(ctl, args.resume)
        info = ctl.submit(lambda: (machine.read_info(), machine.link.offsets())).result(30)  # type: ignore[union-attr]
        offsets: dict[str, Vec3] = info[1]
        report["firmware"] = machine.version
        prof = _env_and_kin(profile, machine.settings, args.machine is not None)
        wcs = {k: v for k, v in offsets.items() if k.startswith("G5")}
        g92 = offsets.get("G92", (0.0, 0.0, 0.0))
        mpos = snap.mpos or (0.0, 0.0, 0.0)
        plan: ResumePlan | None = None
        if summary is not None:
            hdr = summary.header
            wcs = {k: tuple(v) for k, v in hdr.get("wcs", wcs).items()}  # type: ignore[misc]
            g92 = tuple(hdr.get("g92", g92))  # type: ignore[assignment]
            plan = plan_resume(read_program(prog), summary, mpos, wcs=wcs, g92=g92,
                               start_position=tuple(hdr.get("start_position", (0, 0, 0))),  # type: ignore[arg-type]
                               safe_z=prof.safe_z, z_max=prof.envelope.z[1], plunge_feed=prof.cutter.plunge_feed,
                               arc_tolerance=prof.kinematics.arc_tolerance, resume_from=args.resume_from)
            print(f"cellctl stream: resuming at line {plan.start_line}: {plan.reason}"
                  f"{' (with re-entry moves)' if plan.reentry else ''}", file=sys.stderr)
            report["resumed_from"] = plan.start_line
            report["resume_reason"] = plan.reason
            report["prelude"] = list(plan.prelude)
        # ------------------------------------------------------------ pre-flight
        pre_interp = plan.interpreter.copy() if plan else None
        pre = preflight(_from_line(str(prog), plan.start_line) if plan else read_program(prog), prof.envelope,
                        prof.kinematics, wcs=wcs, g92=g92, start=mpos, estimate=not args.no_estimate,
                        interpreter=pre_interp)
        report["preflight"] = _pre_dict(pre)
        for w in pre.warnings(FIRMWARE_LINE_RATE):
            print(f"cellctl stream: warning: {w}", file=sys.stderr)
        if not pre.ok:
            raise EnvelopeError(pre.envelope_message(str(prog)), line=pre.envelope[0].line)
        report["estimate_s"] = pre.estimate_s
        # ------------------------------------------------------------ journal
        if args.journal:
            interp = plan.interpreter.copy() if plan else Interpreter(position=mpos, wcs=wcs)
            if plan is None:
                interp.g92 = g92
            header = {"program": str(prog.resolve()), "sha256": checksum, "lines_total": total, "wcs": wcs,
                      "check": bool(args.check),
                      "g92": g92, "start_position": mpos, "started": time.time(), "port": port}
            journal = JobJournal(args.journal, header=None if plan else header, interpreter=interp,
                                 append=plan is not None)
            if plan is not None:
                journal.on_resume(plan.start_line, {"reason": plan.reason, "prelude": list(plan.prelude),
                                                    "mpos": mpos})
        # ------------------------------------------------------------ stream
        if plan is not None:
            ctl.reset().result(10)        # clears a line cut mid-bytes; Idle: no alarm, position kept
            # wait for the banner: Grbl drops what arrives while it re-initialises
            ctl.wait(lambda s: not machine.reset_pending and s.state.startswith("Idle"), 15)
            lines: Iterator[ProgramLine] = _prelude_then(plan.prelude, _from_line(str(prog), plan.start_line))
            count = len(plan.prelude) + pre.lines_total
        else:
            lines, count = read_program(prog), total
        job = Job(lines=lines, total=count, name=prog.name, check=args.check, observer=journal,
                  time_marks=pre.time_marks, estimate_s=pre.estimate_s)
        t_start = time.monotonic()
        ctl.start(job).result(30)
        snap = _watch(ctl, quiet=args.quiet)
        duration = time.monotonic() - t_start
        report.update(_snap_dict(snap, machine, duration))
        return _verdict(snap, args, report)
    except KeyboardInterrupt:
        try:
            ctl.stop().result(5)
            snap = ctl.wait(lambda s: s.job in JOB_ENDED, 10)
            report.update(_snap_dict(snap, machine, time.monotonic() - t0))
        except CellError:
            pass
        report["job_state"] = "stopped"
        raise
    except CellError as err:
        report.setdefault("job_state", "not started")
        report["failure"] = str(err)
        raise
    finally:
        _report(args.report, report)
        if journal is not None:
            journal.close()
        ctl.close()


def _wait_settled(ctl: MachineController, resume: bool) -> MachineSnapshot:
    """Before anything is sent: a resumed controller may still be running what it received."""
    snap = ctl.snapshot()
    if resume:
        deadline = time.monotonic() + 600
        while snap.state.startswith(("Run", "Jog")) and time.monotonic() < deadline:
            time.sleep(0.1)
            snap = ctl.snapshot()
    snap = ctl.wait(lambda s: s.state != "Unknown", 10)
    if snap.state.startswith("Alarm"):
        raise ControllerAlarm(f"{ctl.backend.url}: controller is in Alarm; home ($H) or unlock ($X) with "  # type: ignore[attr-defined]
                              f"`cellctl machine unlock`, then run again", code=None)
    if not snap.state.startswith("Idle"):
        raise DeviceError(f"{ctl.backend.url}: controller is {snap.state}, not Idle; "  # type: ignore[attr-defined]
                          f"resume or reset it first")
    return snap


def _watch(ctl: MachineController, quiet: bool) -> MachineSnapshot:
    tty = sys.stderr.isatty()
    last_print = 0.0
    while True:
        try:
            snap = ctl.wait(lambda s: s.job in JOB_ENDED, 0.25)
            break
        except DeviceError:
            snap = ctl.snapshot()
        now = time.monotonic()
        if not quiet and (tty or now - last_print >= 5.0):
            print(("\r" if tty else "") + _progress(snap, tty), end="" if tty else "\n", file=sys.stderr, flush=True)
            last_print = now
    if not quiet:
        print(("\r" if tty else "") + _progress(snap, tty), file=sys.stderr, flush=True)
    return snap


def _pre_dict(pre: PreflightReport) -> dict[str, Any]:
    return {"lines": pre.lines_total, "envelope_violations": pre.envelope_count,
            "envelope_lines": [i.line for i in pre.envelope], "line_rate_warnings": pre.rate_count,
            "worst_line_rate": round(pre.worst_rate, 1), "worst_line_rate_line": pre.worst_rate_line,
            "gcode_errors": pre.gcode_error_count, "estimate_s": pre.estimate_s}


def _snap_dict(snap: MachineSnapshot, machine: GrblMachine, duration: float) -> dict[str, Any]:
    return {"job_state": snap.job, "message": snap.message, "lines_sent": snap.lines_sent,
            "lines_acked": snap.lines_acked, "last_line": snap.line, "bytes_sent": snap.bytes_sent,
            "errors": [asdict(e) for e in snap.errors], "alarms": [asdict(a) for a in machine.alarms],
            "events": machine.events, "duration_s": round(duration, 3),
            "mean_lines_per_s": round(snap.lines_acked / duration, 1) if duration > 0 else 0.0,
            "final_state": snap.state, "mpos": snap.mpos}


def _verdict(snap: MachineSnapshot, args: argparse.Namespace, report: dict[str, Any]) -> int:
    if args.check:
        for e in snap.errors:
            print(f"{args.file}:{e.line}: error:{e.code} {e.text}", file=sys.stderr)
        if snap.job == JOB_FINISHED:
            if snap.errors:
                raise GcodeError(f"{args.file}: check mode found {len(snap.errors)} error(s), first at line "
                                 f"{snap.errors[0].line}", line=snap.errors[0].line, code=snap.errors[0].code)
            print(f"cellctl stream: {args.file}: check mode: no errors in {snap.lines_acked} lines", file=sys.stderr)
            return 0
    if snap.job == JOB_FINISHED:
        return 0
    if snap.job == JOB_LINK_LOST:
        raise LinkLost(f"{snap.message} after line {snap.line} ({snap.lines_acked} lines acknowledged)"
                       + (f"; resume with --resume --journal {args.journal}" if args.journal else ""))
    if snap.last_alarm is not None:
        raise ControllerAlarm(f"ALARM:{snap.last_alarm.code} {snap.last_alarm.text} (job halted after line "
                              f"{snap.line})", code=snap.last_alarm.code)
    if snap.errors:
        e = snap.errors[0]
        raise GcodeError(f"{args.file}:{e.line}: controller answered error:{e.code} {e.text}; job halted",
                         line=e.line, code=e.code)
    raise DeviceError(f"job {snap.job}: {snap.message}")


__all__ = ["register", "run"]
