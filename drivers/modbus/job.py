"""Stream a G-code file to a Modbus cutter with the job journal, ``--resume`` and a run report.

This is what ``cellctl stream FILE --modbus URL [--profile MAP.toml] [--machine M.toml]
[--journal DIR [--resume]] [--report FILE.json] [--quiet]`` runs (the hook is in
``cellctl/commands/stream.py``). Times s.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from cellctl.errors import CellError, ConfigError, ControllerAlarm, DeviceError, JournalError, LinkLost
from cellctl.fsio import atomic_write_text
from cellctl.gcode import Interpreter
from cellctl.job.journal import JobJournal, read_journal
from cellctl.machine import JOB_ENDED, JOB_FINISHED, JOB_LINK_LOST, Job, MachineController, MachineSnapshot
from cellctl.modbus_profiles import load_regmap
from cellctl.profile import load_profile
from drivers.grbl.program import program_checksum, read_program
from drivers.modbus.machine import ModbusMachine


def stream_modbus_file(program: str, url: str, regmap_path: str | None = None, machine_path: str | None = None,
                       journal_dir: str | None = None, resume: bool = False, report_path: str | None = None,
                       quiet: bool = False) -> int:
    """Stream ``program`` to the Modbus controller at ``url``; 0 when finished, else a CellError."""
    prog = Path(program)
    if not prog.is_file():
        raise ConfigError(f"{prog}: no such G-code file")
    if resume and not journal_dir:
        raise ConfigError("--resume needs --journal DIR")
    rmap = load_regmap(regmap_path)
    machine = load_profile(machine_path)
    checksum = program_checksum(prog)
    lines = list(read_program(prog))     # validates every line before anything is sent
    summary = None
    if resume:
        assert journal_dir is not None
        summary = read_journal(journal_dir)
        if summary.header.get("sha256") != checksum:
            raise JournalError(f"{journal_dir}: journal is for another program (checksum differs from {prog})")
    backend = ModbusMachine(url, rmap, machine, job_dir=journal_dir)
    report: dict[str, Any] = {"program": str(prog), "sha256": checksum, "link": url, "controller": "modbus",
                              "register_map": rmap.source, "lines_total": len(lines), "job_state": "not started"}
    journal: JobJournal | None = None
    ctl = MachineController(backend)
    t0 = time.monotonic()
    try:
        ctl.open()
        if journal_dir:
            mpos = ctl.snapshot().mpos
            header = {"program": str(prog.resolve()), "sha256": checksum, "lines_total": len(lines),
                      "wcs": {"G54": list(machine.work_origin)}, "started": time.time(), "port": url,
                      "controller": "modbus", "start_position": list(mpos) if mpos else None}
            journal = JobJournal(journal_dir, header=None if resume else header, append=resume,
                                 interpreter=None if resume else Interpreter(wcs={"G54": machine.work_origin}))
        job = Job(lines=lines, total=len(lines), name=prog.name, observer=journal)
        if summary is not None:
            assert journal is not None
            resumed_journal = journal

            start = summary.header.get("start_position")

            def resume() -> str:   # on the controller thread: the journal is written from there only
                how = backend.resume_job(job, summary.last_acked, tuple(start) if start else None)
                resumed_journal.on_resume(summary.last_acked + 1, {"reason": how})
                return how

            how = ctl.submit(resume).result(60)
            report["resume"] = how
            if not quiet:
                print(f"cellctl stream: {how}", file=sys.stderr)
        else:
            ctl.start(job).result(60)
        snap = _watch(ctl, quiet)
        s = backend.streamer
        report.update({"job_state": snap.job, "message": snap.message, "lines_acked": snap.lines_acked,
                       "last_line": snap.line, "mpos": snap.mpos, "duration_s": round(time.monotonic() - t0, 3)})
        if s is not None and s.report is not None:
            r = s.report
            report.update({"blocks_total": r.total, "blocks_executed": r.executed, "writes": r.writes,
                           "status_reads": r.status_reads, "timeouts": r.timeouts, "reconnects": r.reconnects,
                           "busy": r.busy, "blocks_per_s": round(r.executed / r.elapsed_s, 1) if r.elapsed_s else 0.0})
        return _verdict(snap, journal_dir)
    except KeyboardInterrupt:
        ctl.stop()
        try:
            snap = ctl.wait(lambda s: s.job in JOB_ENDED, 10)
            report["job_state"] = snap.job
        except CellError:
            report["job_state"] = "stopped"
        raise
    except CellError as err:
        report["failure"] = str(err)
        raise
    finally:
        ctl.close()              # first: the controller thread writes to the journal until it stops
        if journal is not None:
            journal.close()
        if report_path:
            atomic_write_text(report_path, json.dumps(report, indent=2, sort_keys=True) + "\n")


def _watch(ctl: MachineController, quiet: bool) -> MachineSnapshot:
    last = 0.0
    while True:
        try:
            return ctl.wait(lambda s: s.job in JOB_ENDED, 0.25)
        except DeviceError:
            snap = ctl.snapshot()
        now = time.monotonic()
        if not quiet and now - last >= 2.0:
            last = now
            print(f"{100 * snap.progress:5.1f}%  {snap.lines_acked}/{snap.lines_total} lines  {snap.state}",
                  file=sys.stderr, flush=True)


def _verdict(snap: MachineSnapshot, journal_dir: str | None) -> int:
    if snap.job == JOB_FINISHED:
        return 0
    hint = f"; resume with --resume --journal {journal_dir}" if journal_dir else ""
    if snap.job == JOB_LINK_LOST:
        raise LinkLost(f"{snap.message} after line {snap.line}{hint}")
    if snap.last_alarm is not None:
        raise ControllerAlarm(f"{snap.message}; job halted", code=snap.last_alarm.code)
    raise DeviceError(f"job {snap.job}: {snap.message}{hint}")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The Modbus options of ``cellctl stream`` (for the hook in cellctl/commands/stream.py)."""
    p.add_argument("--modbus", metavar="URL", help="stream to a Modbus cutter: tcp://HOST:PORT or "
                                                  "rtu://PATH?baud=19200&parity=N&id=1")
    p.add_argument("--profile", metavar="FILE", help="Modbus register-map TOML (default: cellctl's default map)")
