"""The stages' work: one function per stage, ``run(ctx) -> figures`` (a small JSON-able dict).

A step reads the job's artefacts through ``ctx.job`` and writes only into ``ctx.out`` (the
stage's staging folder, renamed into JOB/<stage>/ when the step returns). Each step raises a
CellError with a one-line cause; the job prefixes the stage's name.
"""

from __future__ import annotations

import importlib
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cellctl.cell.graph import GRAPH

if TYPE_CHECKING:
    from cellctl.cell.job import CellJob


@dataclass
class StageContext:
    job: "CellJob"
    stage: str
    out: Path
    options: dict[str, Any]
    report: Callable[[float | None, str, dict[str, Any]], None]
    cancel: threading.Event = field(default_factory=threading.Event)
    controller: Any = None

    @property
    def params(self) -> dict[str, Any]:
        return self.job.params(self.stage)

    def output(self, name: str) -> Path:
        """Where artefact ``name`` of this stage is written (inside the staging folder)."""
        rel = GRAPH[self.stage].outputs[name]
        return self.out / Path(rel).relative_to(self.stage)

    def progress(self, fraction: float | None, message: str, **data: Any) -> None:
        self.report(fraction, message, data)


_MODULES = {"import": "importing", "calibrate": "calibrate", "reconstruct": "reconstruct", "model": "model",
            "flatten": "flatten", "cam": "cam", "cut": "cut"}


def step(stage: str) -> Callable[[StageContext], dict[str, Any]]:
    return importlib.import_module(f"cellctl.cell.steps.{_MODULES[stage]}").run
