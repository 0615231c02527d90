"""cut: a dry run of the planned program, then — only when asked (``cut=True``) and only after a
passed dry run of the very same program — the real cut, through the job journal.

The dry run is GRBL's check mode ($C: the controller parses every line, nothing moves) or, on a
Modbus cutter, the controller's validation / the simulator (the machine layer's ``check``). A
program changed after its dry run gets a new one before it may cut. The journal lives in
``JOB/cut-journal/`` (outside the staging folder, so it survives a crash): a cut interrupted by a
crash is resumed from it exactly once, and a journal that says the job finished is never cut again
(unless the operator forces the stage: ``cellctl run JOB --force cut --cut`` cuts another sheet).

The machine is reached through the one machine layer (``cellctl.job.runner.run_stream``), by the
profile's controller kind (GRBL or Modbus; a tcp:// or rtu:// ``cut.port`` means Modbus).
"""

from __future__ import annotations

import contextlib
import json
import shutil
import threading
import time
from pathlib import Path
from typing import Any

from cellctl.cell.types import RunCancelled
from cellctl.errors import CellError, ConfigError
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


class _Stream:
    """One pass of the program through the machine layer (``run_stream``). The machine is the TUI's
    controller when it gave one, else one opened from the job's profile; ``ctx.cancel`` stops it
    (the controller's stop: feed hold, then the controller's reset)."""

    def __init__(self, ctx, profile, positions: Path | None) -> None:  # type: ignore[no-untyped-def]
        self.ctx, self.profile, self.positions = ctx, profile, positions

    def run(self, program: Path, *, check: bool, journal: Path | None, resume: bool, report: Path) -> dict[str, Any]:
        from cellctl.job.runner import StreamOptions, run_stream
        from cellctl.machine import MachineController
        from cellctl.machine.factory import open_backend

        ctx = self.ctx
        controller = ctx.controller
        if controller is None:        # run_stream opens it, and closes it when done
            controller = MachineController(open_backend(self.profile, url=_url(ctx, self.profile),
                                                        status_timeout=ctx.params["status_timeout"]))
        pos = open(self.positions, "a") if self.positions and not check else None
        done = threading.Event()

        def watch_cancel() -> None:
            while not done.wait(0.1):
                if ctx.cancel.is_set():
                    with contextlib.suppress(Exception):
                        controller.stop()
                    return

        def on_snapshot(snap) -> None:  # type: ignore[no-untyped-def]
            if pos is not None and snap.wpos is not None:
                pos.write(json.dumps({"t": round(time.time(), 3), "line": snap.line, "wpos": list(snap.wpos),
                                      "mpos": list(snap.mpos or ()), "state": snap.state}) + "\n")
            frac = snap.progress if snap.lines_total else None
            ctx.progress(frac, f"{'dry run' if check else 'cutting'}: line {snap.lines_acked}/{snap.lines_total} "
                               f"{snap.state}", line=snap.lines_acked, total=snap.lines_total, state=snap.state)

        threading.Thread(target=watch_cancel, daemon=True).start()
        try:
            out = run_stream(program, self.profile, StreamOptions(check=check, journal=journal, resume=resume,
                                                                  report=report, quiet=True),
                             controller=controller, on_snapshot=on_snapshot)
        except CellError:
            if ctx.cancel.is_set():
                raise RunCancelled("cut: cancelled; the machine was stopped (the journal resumes the job)") from None
            raise
        finally:
            done.set()
            if pos is not None:
                pos.close()
        return {"job_state": out.job_state, "lines_acked": out.lines_acked, "lines_total": out.lines_total,
                "duration_s": out.duration_s, "check_kind": out.check_kind}


def run(ctx) -> dict:  # type: ignore[no-untyped-def]
    from cellctl.profile import load_profile

    job = ctx.job
    machine_toml = job.root / "machine.toml"
    profile = load_profile(machine_toml)
    program = job.artefact("cam", "program")
    checksum = _checksum(program)
    previous = job.artefact("cut", "dry_run")
    prior = json.loads(previous.read_text()) if previous.is_file() else {}
    stream = _Stream(ctx, profile, ctx.output("positions"))
    url = _url(ctx, profile)
    figures: dict[str, Any] = {"controller": profile.controller, "port": url, "program_sha256": checksum}
    if prior.get("passed") and prior.get("sha256") == checksum and prior.get("port") == url:
        shutil.copyfile(previous, ctx.output("dry_run"))
        figures["dry_run"] = "passed (earlier, same program)"
    else:
        if prior.get("passed"):
            ctx.progress(None, "the program or the machine changed since the dry run: a new dry run first")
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
    if state == "finished" and ctx.options.get("recut"):   # `--force cut --cut`: another sheet, on purpose
        shutil.rmtree(journal)
        state = "none"
    if state == "finished":
        ctx.progress(1.0, "the journal says this program was cut to the end: not cutting it again")
        figures.update(mode="cut", cut="finished earlier (journal)")
        _keep_cut_outputs(job, ctx)
        return figures
    if state == "none" and journal.exists():
        shutil.rmtree(journal)               # a journal of another program or a check run
    if _checksum(program) != checksum:
        raise ConfigError("the program changed during the stage; run again for a new dry run")
    log = Path(ctx.params["executed_log"]) if ctx.params["executed_log"] else None
    log_start = log.stat().st_size if log is not None and log.is_file() else 0
    ctx.progress(0.0, f"{'resuming' if state == 'interrupted' else 'cutting'} on {url}")
    res = stream.run(program, check=False, journal=journal, resume=state == "interrupted", report=ctx.output("report"))
    figures.update(mode="cut", cut=res.get("job_state"), lines=f"{res.get('lines_acked')}/{res.get('lines_total')}",
                   cut_s=res.get("duration_s"), resumed=state == "interrupted")
    if log is not None and log.is_file():   # the blocks this cut executed (a resumed one: since the resume)
        with open(log, "rb") as fh:
            fh.seek(log_start)
            tail = fh.read().decode(errors="replace")
        atomic_write_text(ctx.out / "executed.jsonl", "".join(
            json.dumps(_in_work(json.loads(x), profile)) + "\n" for x in tail.splitlines() if x.strip()))
    return figures


def _in_work(rec: dict[str, Any], profile) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    """An executed-block record with ``wstart``/``wend`` in work coordinates (mm): GRBL's records carry
    the work offset in force (``wco``); a Modbus cutter applies the profile's work origin itself."""
    wco = rec.get("wco") or [0.0, 0.0, 0.0]
    if profile.controller == "modbus" and not any(wco):
        wco = list(profile.work_origin)
    rec["wstart"] = [a - b for a, b in zip(rec["start"], wco)]
    rec["wend"] = [a - b for a, b in zip(rec["end"], wco)]
    return rec


def _keep_cut_outputs(job, ctx) -> None:  # type: ignore[no-untyped-def]
    for name in ("stream.json", "positions.jsonl", "executed.jsonl"):
        p = job.root / "cut" / name
        if p.is_file():
            shutil.copyfile(p, ctx.out / name)


__all__ = ["run"]
