"""Reading the job's reports for the screens (JSON artefacts; missing or unreadable -> empty)."""

from __future__ import annotations

import json
from typing import Any

from cellctl.tui.operations import JobLike, find_artefact


def stage_report(job: JobLike | None, stage: str) -> dict[str, Any]:
    """The stage's report.json, or {} while it has none."""
    path = find_artefact(job, stage, "report")
    if path is None:
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def stage_figures(job: JobLike | None, stage: str) -> dict[str, Any]:
    if job is None:
        return {}
    for st in job.status():
        if st.name == stage:
            return dict(st.figures)
    return {}
