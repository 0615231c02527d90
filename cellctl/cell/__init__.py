"""The capture-to-cut job: a job folder, its stage graph, its manifest and its report.

``create_job`` / ``open_job`` give a :class:`CellJob`; ``CellJob.run`` runs the stale stages of
:data:`STAGES` (import -> calibrate -> reconstruct -> model -> flatten -> cam -> cut). The CLI
(``cellctl job``, ``cellctl run``) and the TUI both drive this API (docs/contracts.md).
"""

from cellctl.cell.create import create_job
from cellctl.cell.job import CellJob, open_job
from cellctl.cell.types import STAGES, FrameInfo, ParamError, ParamSpec, ProgressEvent, RunCancelled, StageState

__all__ = ["STAGES", "CellJob", "StageState", "ParamSpec", "ProgressEvent", "FrameInfo", "RunCancelled",
           "ParamError", "create_job", "open_job"]
