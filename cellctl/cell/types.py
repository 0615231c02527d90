"""The values the cell job hands to its drivers (the CLI and the TUI): states, parameters, progress."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cellctl.errors import CellError, ConfigError

#: the stage graph, in order; each stage reads what the ones before it wrote
STAGES = ("import", "calibrate", "reconstruct", "model", "flatten", "cam", "cut")
STATES = ("fresh", "stale", "failed", "never", "running")


@dataclass(frozen=True)
class StageState:
    """One stage as it stands: ``state`` one of :data:`STATES`; ``figures`` its key figures from the
    last successful run; ``duration_s`` that run's wall time; ``error`` the last failure's line;
    ``outputs`` the artefact paths relative to the job folder."""

    name: str
    state: str
    figures: dict[str, Any] = field(default_factory=dict)
    duration_s: float | None = None
    error: str | None = None
    outputs: tuple[str, ...] = ()


@dataclass(frozen=True)
class ParamSpec:
    """A stage parameter: kind "float" | "int" | "str" | "bool" | "choice"; limits inclusive."""

    name: str
    kind: str
    default: Any
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    unit: str = ""
    help: str = ""


@dataclass(frozen=True)
class ProgressEvent:
    """What a running stage reports: ``fraction`` 0..1 when known; ``data`` per stage (flatten: one
    Table-2 row per iteration; reconstruct: ``ba_iteration``, ``cost``)."""

    stage: str
    fraction: float | None
    message: str
    data: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class FrameInfo:
    """One imported frame; ``targets``/``dots``/``view_error_px`` once reconstruct has run (px)."""

    name: str
    path: Path
    sha256: str
    excluded: bool
    targets: int | None = None
    dots: int | None = None
    view_error_px: float | None = None


class RunCancelled(CellError):
    """The run was cancelled; the interrupted stage left the job as it was before it started."""

    exit_code = 130


class ParamError(ConfigError):
    """A parameter value that does not parse or is out of range."""

    def __init__(self, stage: str, name: str, reason: str) -> None:
        super().__init__(f"{stage}.{name}: {reason}")
        self.stage, self.name, self.reason = stage, name, reason
