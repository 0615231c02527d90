"""A stage in its own process (``python -m cellctl.cell.worker``), watched from the caller's thread:
its progress lines forwarded, a cancel turned into a termination, its result or error read back."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cellctl.cell.types import ProgressEvent, RunCancelled
from cellctl.errors import CellError

Progress = Callable[[ProgressEvent], None]


def run_stage_process(root: Path, stage: str, staging: Path, options: dict[str, Any], emit: Progress,
                      cancel: threading.Event, logs: Path) -> tuple[str, Any]:
    """Run ``stage`` of the job at ``root`` in a child process: ("result", figures) or ("error",
    {type, message}). ``cancel`` terminates it (the cut stage first stops the machine: SIGTERM, up
    to 30 s) and raises RunCancelled. Progress lines go to ``emit`` as they come."""
    logs.mkdir(exist_ok=True)
    with open(logs / f"{stage}.log", "w") as log:
        proc = subprocess.Popen([sys.executable, "-m", "cellctl.cell.worker", str(root), stage, str(staging),
                                 json.dumps(options)], stdout=subprocess.PIPE, stderr=log, text=True,
                                env={**os.environ, "CELLCTL_STAGE_PARENT": str(os.getpid())})
        lines: list[str] = []
        reader = threading.Thread(target=_pump, args=(proc, stage, emit, lines), daemon=True)
        reader.start()
        try:
            while proc.poll() is None:
                if cancel.is_set():
                    proc.terminate()      # the cut stage stops the machine first
                    try:
                        proc.wait(30 if stage == "cut" else 5)
                    except subprocess.TimeoutExpired:
                        proc.kill()
                        proc.wait()
                    raise RunCancelled(f"{stage}: cancelled; the job is as it was before the stage")
                time.sleep(0.05)
        except BaseException:          # Ctrl-C, or the caller's own error
            if proc.poll() is None:
                if stage == "cut":          # let it stop the machine first
                    proc.terminate()
                    with contextlib.suppress(subprocess.TimeoutExpired):
                        proc.wait(30)
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
            raise
        reader.join(5)
    results = [json.loads(x) for x in lines]
    for r in results:
        if "result" in r:
            return "result", r["result"]
    for r in results:
        if "error" in r:
            return "error", r["error"]
    tail = (logs / f"{stage}.log").read_text().strip().splitlines()[-1:] or [f"exit status {proc.returncode}"]
    raise CellError(f"{stage}: the stage process ended without a result ({tail[0]}; see {logs / (stage + '.log')})")


def _pump(proc: subprocess.Popen, stage: str, emit: Progress, keep: list[str]) -> None:
    """Forward the worker's progress lines; keep its result / error lines."""
    assert proc.stdout is not None
    for line in proc.stdout:
        try:
            msg = json.loads(line)
        except json.JSONDecodeError:
            continue
        if "event" in msg:
            ev = msg["event"]
            with contextlib.suppress(Exception):  # a faulty progress callback must not stop the stage
                emit(ProgressEvent(stage, ev.get("fraction"), ev.get("message", ""), ev.get("data", {})))
        else:
            keep.append(line)
