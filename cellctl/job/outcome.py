"""How a run of :func:`cellctl.job.runner.run_stream` ends: the job followed to its end (:func:`watch`),
then its verdict - the :class:`StreamOutcome` of a job that finished well, or the :class:`CellError`
that says how it ended (:func:`verdict`, :func:`check_failed`). Times s."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cellctl.errors import ControllerAlarm, DeviceError, GcodeError, LinkLost
from cellctl.job.options import StreamOptions
from cellctl.job.report import progress_line
from cellctl.machine.controller import MachineController
from cellctl.machine.snapshot import JOB_ENDED, JOB_FINISHED, JOB_LINK_LOST, JobError, MachineSnapshot

#: s between progress lines
PROGRESS_EVERY_S = 5.0


@dataclass(frozen=True)
class StreamOutcome:
    """A run that ended well: ``job_state`` finished; ``report`` the dict written to ``opts.report``."""

    job_state: str
    lines_acked: int
    lines_total: int
    duration_s: float
    report: dict[str, Any]
    check_kind: str | None = None      # "grbl $C" | "modbus simulator" when opts.check

    @classmethod
    def of(cls, snap: MachineSnapshot, duration: float, report: dict[str, Any],
           check_kind: str | None) -> StreamOutcome:
        """The outcome of the job the final ``snap`` shows, ``duration`` s after its start."""
        return cls(snap.job, snap.lines_acked, snap.lines_total, round(duration, 3), report, check_kind)


def watch(ctl: MachineController, on_snapshot: Callable[[MachineSnapshot], None] | None, quiet: bool,
          say: Callable[[str], None]) -> MachineSnapshot:
    """Until the job ends: snapshots to ``on_snapshot`` (~4 Hz), a progress line every 5 s."""
    last_print = 0.0
    while True:
        try:
            snap = ctl.wait(lambda s: s.job in JOB_ENDED, 0.25)
            break
        except DeviceError:
            snap = ctl.snapshot()
        if on_snapshot is not None:
            on_snapshot(snap)
        now = time.monotonic()
        if not quiet and now - last_print >= PROGRESS_EVERY_S:
            say(progress_line(snap))
            last_print = now
    if on_snapshot is not None:
        on_snapshot(snap)
    if not quiet:
        say(progress_line(snap))
    return snap


def check_failed(prog: Path, errors: list[JobError] | tuple[JobError, ...], say: Callable[[str], None]) -> None:
    """Check mode found ``errors``: each one to ``say``, then :class:`GcodeError` naming the first."""
    for e in errors:
        say(f"{prog}:{e.line}: error:{e.code} {e.text}")
    raise GcodeError(f"{prog}: check mode found {len(errors)} error(s), first at line {errors[0].line}",
                     line=errors[0].line, code=errors[0].code)


def verdict(snap: MachineSnapshot, opts: StreamOptions, prog: Path, say: Callable[[str], None]) -> None:
    """Nothing when the job of the final ``snap`` finished (check mode: without errors); otherwise the
    :class:`CellError` that says how it ended (link lost, alarm, controller error), with the resume hint."""
    if opts.check and snap.job == JOB_FINISHED:
        if snap.errors:
            check_failed(prog, snap.errors, say)
        say(f"{prog}: check mode: no errors in {snap.lines_acked} lines")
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


__all__ = ["StreamOutcome", "check_failed", "verdict", "watch"]
