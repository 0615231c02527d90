"""cut: a dry run of the planned program, then — only when asked (``cut=True``) and only after a
passed dry run of the very same program — the real cut, through the job journal.

The dry run is GRBL's check mode ($C: the controller parses every line, nothing moves) or, on a
Modbus cutter, the controller's validation / the simulator (the machine layer's ``check``). A
program changed after its dry run gets a new one before it may cut. The journal lives in
``JOB/cut-journal/`` (outside the staging folder, so it survives a crash): a cut interrupted by a
crash is resumed from it exactly once, and a journal that says the job finished is never cut again.

The machine is reached through the one machine layer (``cellctl.job.runner.run_stream``); where
that layer is not in this build the stage runs ``cellctl stream`` in a child process instead.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from cellctl.errors import CellError, ConfigError, DeviceError
from cellctl.fsio import atomic_write_text

JOURNAL = "cut-journal"


def _checksum(program: Path) -> str:
    from drivers.grbl.program import program_checksum

    return program_checksum(program)


def _journal_state(journal: Path, checksum: str) -> str:
    """"none" (no journal for this program), "finished", or "interrupted"."""
    from cellctl.job.journal import read_journal

    if not (journal / "journal.log").is_file():
        return "none"
    try:
        s = read_journal(journal)
    except CellError:
        return "none"
    if s.header.get("sha256") != checksum or s.header.get("check"):
        return "none"
    return "finished" if s.ended == "finished" else "interrupted"


def _url(ctx, profile) -> str:  # type: ignore[no-untyped-def]
    return ctx.params["port"] or profile.port


def _have_runner() -> bool:
    try:
        import cellctl.job.runner  # noqa: F401
        import cellctl.machine.factory  # noqa: F401
    except ImportError:
        return False
    return True


class _Stream:
    """One pass of the program through the machine: in-process over the machine layer, or through
    ``cellctl stream`` in a child process. ``cancel`` stops the machine (feed hold + stop / SIGINT)."""

    def __init__(self, ctx, profile, machine_toml: Path, positions: Path | None) -> None:  # type: ignore[no-untyped-def]
        self.ctx, self.profile, self.machine_toml, self.positions = ctx, profile, machine_toml, positions

    def run(self, program: Path, *, check: bool, journal: Path | None, resume: bool, report: Path) -> dict[str, Any]:
        if _have_runner():
            return self._runner(program, check, journal, resume, report)
        return self._cli(program, check, journal, resume, report)

    def _runner(self, program: Path, check: bool, journal: Path | None, resume: bool, report: Path) -> dict[str, Any]:
        from cellctl.job.runner import StreamOptions, run_stream
        from cellctl.machine import MachineController
        from cellctl.machine.factory import open_backend

        ctx = self.ctx
        controller = ctx.controller
        own = controller is None
        if own:
            controller = MachineController(open_backend(self.profile, url=_url(ctx, self.profile),
                                                        status_timeout=ctx.params["status_timeout"]))
        pos = open(self.positions, "a") if self.positions and not check else None
        done = threading.Event()

        def watch_cancel() -> None:
            while not done.wait(0.1):
                if ctx.cancel.is_set():
                    controller.stop()
                    return

        def on_snapshot(snap) -> None:  # type: ignore[no-untyped-def]
            if pos is not None and snap.wpos is not None:
                pos.write(json.dumps({"t": time.time(), "line": snap.line, "wpos": list(snap.wpos),
                                      "mpos": list(snap.mpos or ()), "state": snap.state}) + "\n")
            frac = snap.progress if snap.lines_total else None
            ctx.progress(frac, f"{'dry run' if check else 'cutting'}: line {snap.lines_acked}/{snap.lines_total}"
                               f" {snap.state}", line=snap.lines_acked, total=snap.lines_total, state=snap.state)

        threading.Thread(target=watch_cancel, daemon=True).start()
        try:
            out = run_stream(program, self.profile, StreamOptions(check=check, journal=journal, resume=resume,
                                                                  report=report, quiet=True),
                             controller=controller, on_snapshot=on_snapshot)
        finally:
            done.set()
            if pos is not None:
                pos.close()
            if own:
                controller.close()
        return {"job_state": out.job_state, "lines_acked": out.lines_acked, "lines_total": out.lines_total,
                "duration_s": out.duration_s, "check_kind": getattr(out, "check_kind", "check" if check else None)}

    def _cli(self, program: Path, check: bool, journal: Path | None, resume: bool, report: Path) -> dict[str, Any]:
        ctx, prof = self.ctx, self.profile
        url = _url(ctx, prof)
        modbus = prof.controller == "modbus" or url.startswith(("tcp://", "rtu://"))
        if check and modbus:
            return self._preflight_only(program, report)
        cmd = [sys.executable, "-m", "cellctl.cli", "stream", str(program), "--machine", str(self.machine_toml),
               "--report", str(report), "--quiet"]
        cmd += ["--modbus", url] if modbus else ["--port", url]
        if check:
            cmd.append("--check")
        if journal is not None:
            cmd += ["--journal", str(journal)] + (["--resume"] if resume else [])
        ctx.progress(None, f"{'dry run' if check else 'cutting'}: cellctl stream to {url}")

        def die_with_parent() -> None:
            import ctypes

            ctypes.CDLL(None).prctl(1, signal.SIGINT)  # a killed stage stops the stream like Ctrl-C

        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                preexec_fn=die_with_parent)
        while proc.poll() is None:
            if ctx.cancel.is_set():
                proc.send_signal(signal.SIGINT)  # cellctl stream stops the machine on Ctrl-C
                proc.wait(30)
                break
            time.sleep(0.1)
        err = (proc.stderr.read() if proc.stderr else "").strip().splitlines()
        rep = json.loads(report.read_text()) if report.is_file() else {}
        if proc.returncode != 0:
            line = err[-1] if err else f"exit status {proc.returncode}"
            line = line.split(": error: ", 1)[-1]
            cls = DeviceError if proc.returncode == 3 else CellError
            raise cls(line)
        return {"job_state": rep.get("job_state", "finished"), "lines_acked": rep.get("lines_acked"),
                "lines_total": rep.get("lines_total"), "duration_s": rep.get("duration_s"),
                "check_kind": ("grbl $C check mode" if check else None)}

    def _preflight_only(self, program: Path, report: Path) -> dict[str, Any]:
        """A Modbus cutter without the machine layer: the pre-flight (every move inside the envelope)."""
        from cellctl.machine.preflight import preflight
        from drivers.grbl.program import read_program

        prof = self.profile
        pre = preflight(read_program(program), prof.envelope, prof.kinematics, {"G54": tuple(prof.work_origin)})
        rep = {"check_kind": "pre-flight (envelope, G-code)", "ok": pre.ok and not pre.gcode_error_count,
               "lines_total": pre.lines_total, "estimate_s": pre.estimate_s}
        atomic_write_text(report, json.dumps(rep, default=str) + "\n")
        if not pre.ok:
            raise ConfigError(f"dry run: {pre.envelope_message(str(program))}")
        if pre.gcode_error_count:
            raise ConfigError(f"dry run: {pre.warnings()[-1]}")
        lines = pre.lines_total
        return {"job_state": "checked", "lines_acked": lines, "lines_total": lines, "duration_s": 0.0,
                "check_kind": rep["check_kind"]}


def run(ctx) -> dict:  # type: ignore[no-untyped-def]
    from cellctl.profile import load_profile

    job = ctx.job
    machine_toml = job.root / "machine.toml"
    profile = load_profile(machine_toml)
    program = job.artefact("cam", "program")
    checksum = _checksum(program)
    previous = job.artefact("cut", "dry_run")
    prior = json.loads(previous.read_text()) if previous.is_file() else {}
    stream = _Stream(ctx, profile, machine_toml, ctx.output("positions"))
    url = _url(ctx, profile)
    figures: dict[str, Any] = {"controller": profile.controller, "port": url, "program_sha256": checksum}
    if prior.get("passed") and prior.get("sha256") == checksum:
        shutil.copyfile(previous, ctx.output("dry_run"))
        figures["dry_run"] = "passed (earlier, same program)"
    else:
        if prior.get("passed"):
            ctx.progress(None, "the program changed since its dry run: a new dry run first")
        ctx.progress(0.0, f"dry run on {url}")
        t0 = time.monotonic()
        res = stream.run(program, check=True, journal=None, resume=False, report=ctx.out / "dry-run-stream.json")
        rec = {"sha256": checksum, "passed": True, "port": url, "at": time.time(),
               "duration_s": round(time.monotonic() - t0, 3), **res}
        atomic_write_text(ctx.output("dry_run"), json.dumps(rec, indent=1, default=str) + "\n")
        figures["dry_run"] = f"passed ({res.get('check_kind') or 'check'})"
    if not ctx.options.get("cut"):
        figures["mode"] = "dry-run"
        return figures
    journal = job.root / JOURNAL
    state = _journal_state(journal, checksum)
    if state == "finished":
        ctx.progress(1.0, "the journal says this program was cut to the end: not cutting it again")
        figures.update(mode="cut", cut="finished earlier (journal)")
        _keep_cut_outputs(job, ctx)
        return figures
    if state == "none" and journal.exists():
        shutil.rmtree(journal)               # a journal of another program or a check run
    if _checksum(program) != checksum:
        raise ConfigError("the program changed during the stage; run again for a new dry run")
    ctx.progress(0.0, f"{'resuming' if state == 'interrupted' else 'cutting'} on {url}")
    res = stream.run(program, check=False, journal=journal, resume=state == "interrupted", report=ctx.output("report"))
    figures.update(mode="cut", cut=res.get("job_state"), lines=f"{res.get('lines_acked')}/{res.get('lines_total')}",
                   cut_s=res.get("duration_s"), resumed=state == "interrupted")
    log = ctx.params["executed_log"]
    if log and Path(log).is_file():
        shutil.copyfile(log, ctx.out / "executed.jsonl")
    return figures


def _keep_cut_outputs(job, ctx) -> None:  # type: ignore[no-untyped-def]
    for name in ("stream.json", "positions.jsonl", "executed.jsonl"):
        p = job.root / "cut" / name
        if p.is_file():
            shutil.copyfile(p, ctx.out / name)


__all__ = ["run", "os"]
