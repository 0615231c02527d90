"""What the terminal UI does, as blocking calls for its worker threads (no Textual here).

:class:`Operations` holds the controller (never a driver), the cell job (or a lone program) and the
cut gate. Each method blocks, reports through ``progress`` and honours ``cancel``; the app runs them
in Textual workers. Stage runs go through ``CellJob.run`` only, so a cancelled stage leaves the job
as before it started (the cell stages its outputs and renames them in on success).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from cellctl.errors import CellError, ConfigError
from cellctl.machine import MachineController
from cellctl.profile import MachineProfile, load_profile
from cellctl.tui.safety import CutGate, file_sha256

Progress = Callable[[Any], None]
PROGRAM_NAMES = ("program",)   # the cam stage's G-code artefact


class Cancelled(CellError):
    """The operator cancelled the work; nothing was changed."""


class JobLike(Protocol):   # the part of cellctl.cell.CellJob the UI uses (docs/contracts.md)
    root: Path

    def status(self) -> list[Any]: ...
    def artefact(self, stage: str, name: str) -> Path: ...
    def run(self, **kw: Any) -> list[Any]: ...


@dataclass(frozen=True)
class DryRunResult:
    ok: bool
    message: str


def find_artefact(job: JobLike | None, stage: str, *names: str) -> Path | None:
    """The first of ``names`` the job has for ``stage`` that exists on disk, else None."""
    if job is None:
        return None
    for name in names:
        try:
            p = Path(job.artefact(stage, name))
        except (CellError, KeyError, ValueError):
            continue
        if p.exists():
            return p
    return None


class Operations:
    """The UI's blocking work: stage runs, dry runs and real cuts."""

    def __init__(self, controller: MachineController | None, job: JobLike | None = None,
                 program: Path | None = None, profile: MachineProfile | None = None) -> None:
        self.controller = controller
        self.job = job
        self._program = program
        self.profile = profile
        self.gate = CutGate()

    # ----------------------------------------------------------- the program
    def program(self) -> Path | None:
        """The G-code to cut: the lone program, or the job's cam output."""
        if self._program is not None:
            return self._program
        return find_artefact(self.job, "cam", *PROGRAM_NAMES)

    def program_sha(self) -> str | None:
        p = self.program()
        return file_sha256(p) if p is not None and p.is_file() else None

    def job_mode(self) -> bool:
        return self.job is not None and self._program is None

    # -------------------------------------------------------------- stages
    def next_stage(self) -> str | None:
        """The first stage (before cut) that is not fresh."""
        if self.job is None:
            return None
        for st in self.job.status():
            if st.name != "cut" and st.state != "fresh":
                return st.name
        return None

    def run_stages(self, kind: str, stage: str | None, progress: Progress, cancel: threading.Event) -> list[Any]:
        """``kind``: "next" (the next stale stage), "all" (to cam), "rerun" (``stage`` again, forced)."""
        if self.job is None:
            raise ConfigError("no job open: start cellctl tui with a job folder (or --sim)")
        if kind == "next":
            nxt = self.next_stage()
            if nxt is None:
                raise ConfigError("every stage up to cam is fresh; rerun one with f")
            kw: dict[str, Any] = {"until": nxt}
        elif kind == "all":
            kw = {"until": "cam"}
        else:
            if stage is None or stage == "cut":
                raise ConfigError("choose a stage before cut to rerun (the Cut screen runs the cut)")
            kw = {"from_": stage, "until": stage, "force": (stage,)}
        return self.job.run(progress=progress, cancel=cancel, controller=self.controller, **kw)

    # ----------------------------------------------------------------- cut
    def dry_run(self, progress: Progress, cancel: threading.Event) -> DryRunResult:
        """Dry-run the program a real cut would run (GRBL: $C on this controller; Modbus: on the cutter
        simulator); a pass opens the cut gate for exactly this program."""
        prog = self.program()
        if prog is None:
            raise ConfigError("no program to dry-run (run the stages to cam first)")
        sha = file_sha256(prog)
        try:
            if self.job_mode():
                assert self.job is not None
                states = self.job.run(until="cut", force=("cut",), progress=progress, cancel=cancel,
                                      controller=self.controller)
                cut = [s for s in states if s.name == "cut"][-1]
                ok = cut.state == "fresh" and not cut.error
                how = cut.figures.get("check_kind") or "dry run"
                result = DryRunResult(ok, f"dry run of {prog.name}: {'passed' if ok else 'failed'} ({how})")
            else:
                out = self._stream(prog, True, cancel)
                result = DryRunResult(True, f"dry run of {prog.name}: passed ({out.check_kind}, "
                                            f"{out.lines_acked} lines)")
        except Cancelled:
            self.gate.record(sha, False)
            raise
        except CellError as err:
            result = DryRunResult(False, f"dry run of {prog.name}: failed: {err}")
        self.gate.record(sha, result.ok)
        return result

    def real_cut(self, progress: Progress, cancel: threading.Event) -> str:
        """Run the real cut (the caller has asked the operator); refused without a passed dry run."""
        prog = self.program()
        why = self.gate.why_not(file_sha256(prog) if prog else None)
        if why is not None:
            raise ConfigError(why)
        assert prog is not None
        if self.job_mode():
            assert self.job is not None
            self.job.run(until="cut", cut=True, progress=progress, cancel=cancel, controller=self.controller)
        else:
            self._stream(prog, False, cancel)
        return f"cut of {prog.name} finished"

    def _stream(self, prog: Path, check: bool, cancel: threading.Event) -> Any:
        """One run of the program through the one job runner, on the UI's own controller."""
        from cellctl.job.runner import StreamOptions, run_stream

        ctl = self.controller
        if ctl is None:
            raise ConfigError("no machine connected")

        def watch(_snap: Any) -> None:   # run_stream calls this about 4 Hz on this worker thread
            if cancel.is_set():
                ctl.stop().result(10)
                raise Cancelled(f"{prog.name}: cancelled; the machine was stopped")

        return run_stream(prog, self.profile or load_profile(), StreamOptions(check=check), controller=ctl,
                          on_snapshot=watch)


__all__ = ["Operations", "DryRunResult", "Cancelled", "find_artefact"]
