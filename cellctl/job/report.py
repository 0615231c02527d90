"""The run report of :func:`cellctl.job.runner.run_stream`: the same keys for both kinds of machine,
written atomically whatever happens (docs/contracts.md lists the keys). Times s, positions mm."""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from cellctl.fsio import atomic_write_text
from cellctl.job.options import StreamOptions
from cellctl.machine.preflight import PreflightReport
from cellctl.machine.snapshot import MachineSnapshot
from cellctl.profile import MachineProfile


def base_report(prog: Path, profile: MachineProfile, opts: StreamOptions) -> dict[str, Any]:
    """The report's keys before anything ran (the same for both kinds of machine)."""
    return {"program": str(prog), "sha256": None, "controller": profile.controller, "port": profile.port,
            "link": profile.port, "lines_total": 0, "lines_sent": 0, "lines_acked": 0, "check": bool(opts.check),
            "check_kind": None, "job_state": "not started", "errors": [], "alarms": [], "events": [],
            "duration_s": 0.0, "bytes_sent": 0, "mean_lines_per_s": 0.0}


def write_report(path: Path | None, report: dict[str, Any]) -> None:
    """Write the run report JSON atomically (nothing when ``path`` is None)."""
    if path is not None:
        atomic_write_text(path, json.dumps(report, indent=2, sort_keys=True, default=str) + "\n")


def progress_line(snap: MachineSnapshot) -> str:
    """``" 42.0%  420/1000 lines  ETA 00:01:10  Run"``."""
    eta = "--:--" if snap.eta_s is None else time.strftime("%H:%M:%S", time.gmtime(snap.eta_s))
    return f"{100.0 * snap.progress:5.1f}%  {snap.lines_acked}/{snap.lines_total} lines  ETA {eta}  {snap.state}"


def preflight_dict(pre: PreflightReport) -> dict[str, Any]:
    return {"lines": pre.lines_total, "envelope_violations": pre.envelope_count,
            "envelope_lines": [i.line for i in pre.envelope], "line_rate_warnings": pre.rate_count,
            "worst_line_rate": round(pre.worst_rate, 1), "worst_line_rate_line": pre.worst_rate_line,
            "gcode_errors": pre.gcode_error_count, "estimate_s": pre.estimate_s}


def snapshot_dict(snap: MachineSnapshot, duration: float) -> dict[str, Any]:
    return {"job_state": snap.job, "message": snap.message, "lines_sent": snap.lines_sent,
            "lines_acked": snap.lines_acked, "last_line": snap.line, "bytes_sent": snap.bytes_sent,
            "errors": [asdict(e) for e in snap.errors], "duration_s": round(duration, 3),
            "mean_lines_per_s": round(snap.lines_acked / duration, 1) if duration > 0 else 0.0,
            "final_state": snap.state, "mpos": snap.mpos}


__all__ = ["base_report", "write_report", "progress_line", "preflight_dict", "snapshot_dict"]
