"""A journalled job continued (``--resume``) by :func:`cellctl.job.runner.run_stream`: the journal
checked against the program (:func:`journal_for`); GRBL: the resume planned on the host from the
journal and the machine position (:func:`plan_from_journal`, over :mod:`cellctl.job.resume`) and the
lines sent from there (:func:`prelude_then`, :func:`from_line`); Modbus: the job resumed on the
controller from its own counters (:func:`resume_on_controller`). Positions mm.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from cellctl.errors import JournalError
from cellctl.job.journal import JobJournal, JournalSummary, read_journal
from cellctl.job.resume import ResumePlan, plan_resume
from cellctl.machine.controller import MachineController
from cellctl.machine.snapshot import Job
from cellctl.profile import MachineProfile
from drivers.grbl.program import ProgramLine, read_program

Vec3 = tuple[float, float, float]


def journal_for(directory: Path, prog: Path, checksum: str) -> JournalSummary:
    """The journal in ``directory``, which must be of a streamed run of this very program (``checksum``
    its sha256); :class:`JournalError` otherwise."""
    summary = read_journal(directory)
    if summary.header.get("sha256") != checksum:
        raise JournalError(f"{directory}: journal is for another program (checksum differs from {prog})")
    if summary.header.get("check"):
        raise JournalError(f"{directory}: journal of a --check run (nothing moved); stream the job afresh")
    return summary


def plan_from_journal(prog: Path, summary: JournalSummary, prof: MachineProfile, mpos: Vec3, wcs: dict,
                      g92: Vec3, resume_from: int | None) -> tuple[ResumePlan, str]:
    """GRBL: where to resume ``prog`` and the lines that bring the machine there (machine position
    ``mpos`` mm, the profile's safe Z, plunge feed and arc tolerance), and the operator's line saying so."""
    hdr = summary.header
    plan = plan_resume(read_program(prog), summary, mpos, wcs=wcs, g92=g92,
                       start_position=tuple(hdr.get("start_position", (0, 0, 0))),  # type: ignore[arg-type]
                       safe_z=prof.safe_z, z_max=prof.envelope.z[1], plunge_feed=prof.cutter.plunge_feed,
                       arc_tolerance=prof.kinematics.arc_tolerance, resume_from=resume_from)
    how = f"resuming at line {plan.start_line}: {plan.reason}{' (with re-entry moves)' if plan.reentry else ''}"
    return plan, how


def resume_on_controller(ctl: MachineController, machine: Any, job: Job, summary: JournalSummary,
                         journal: JobJournal) -> str:
    """Modbus: the controller's counters (or, when it lost the job, the journal) say where to go on.
    Returns how the job was resumed (for the operator and the report)."""
    start = summary.header.get("start_position")

    def resume() -> str:   # on the controller thread: the journal is written from there only
        how = machine.resume_job(job, summary.last_acked, tuple(start) if start else None)
        journal.on_resume(summary.last_acked + 1, {"reason": how})
        return how

    return ctl.submit(resume).result(60)


def prelude_then(prelude: tuple[str, ...], rest: Iterator[ProgramLine]) -> Iterator[ProgramLine]:
    """The resume plan's prelude lines (source line 0), then ``rest``."""
    for text in prelude:
        yield ProgramLine(text.replace(" ", ""), 0)
    yield from rest


def from_line(path: Path, start: int) -> Iterator[ProgramLine]:
    """The program at ``path`` from source line ``start`` on."""
    for pl in read_program(path):
        if pl.source >= start:
            yield pl


__all__ = ["from_line", "journal_for", "plan_from_journal", "prelude_then", "resume_on_controller"]
