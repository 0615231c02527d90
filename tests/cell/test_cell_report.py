"""JOB/report.html: self-contained, every section and figure there, its tables equal to the
job's artefacts. (With the executed path: the end of the cut test in test_cell_cut.py.)"""

from __future__ import annotations

from pathlib import Path

from cellctl.cell import open_job
from cellctl.cell.report import write_report

from .reportcheck import check_report


def test_report_sections_before_the_cut(job: Path) -> None:
    path = write_report(open_job(job))
    assert path == job / "report.html"
    check_report(job, executed=False)
