"""SIGKILL during each stage: every finished artefact and the manifest stay valid, the killed
stage's previous outputs are intact, no stage process is left behind, and ``cellctl run JOB``
resumes at the interrupted stage. (The cut stage killed mid-cut: tests/cell/test_cell_cut.py.)"""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

import pytest

from cellctl.cell import STAGES, open_job

from .conftest import CELLCTL, cellctl, hashes, kill_on_line, kill_when_running, states

#: a parameter change that makes the stage stale and still lets it succeed
CHANGE = {"import": ("min_frames", "2"), "calibrate": ("min_views", "3"), "reconstruct": ("min_points", "11"),
          "model": ("smooth_iterations", "9"), "flatten": ("max_iter", "29"), "cam": ("kerf", "0.2")}


def workers_of(job: Path) -> list[int]:
    out = []
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if b"cellctl.cell.worker" in cmd and str(job).encode() in cmd:
                out.append(int(pid))
    return out


#: where each stage is killed: as it starts, and reconstruct in its bundle adjustment (its first progress line)
KILL_AT = {s: None for s in CHANGE if s != "reconstruct"} | {"reconstruct": "reconstruct: bundle adjustment iteration"}


@pytest.mark.slow
@pytest.mark.parametrize("stage,marker", KILL_AT.items())
def test_sigkill_during_a_stage_then_resume(job: Path, stage: str, marker: str | None) -> None:
    before = hashes(job)
    name, value = CHANGE[stage]
    open_job(job).set_param(stage, name, value)
    proc = subprocess.Popen([*CELLCTL, "run", str(job), "--until", "cam", *([] if marker else ["--quiet"])],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if marker:
        kill_on_line(proc, marker)
    else:
        kill_when_running(proc, job, stage, 0.0)
    for _ in range(50):                              # the stage's process dies with its parent
        if not workers_of(job):
            break
        time.sleep(0.1)
    assert workers_of(job) == []
    man = json.loads((job / "manifest.json").read_text())    # valid JSON, the old records kept
    assert man["running"]["stage"] == stage
    i = STAGES.index(stage)
    st = states(job)
    assert all(st[s] == "fresh" for s in STAGES[:i]), st
    assert st[stage] == "stale"
    assert hashes(job) == before                     # nothing written over: staged outputs never renamed in
    for rel in before:
        assert (job / rel).is_file(), rel
    out = cellctl("run", job, "--until", "cam")
    started = [ln.split(":")[0] for ln in out.stderr.splitlines() if ln.endswith(": started")]
    assert started[0] == stage
    assert all(f"{s}: fresh, skipped" in out.stderr for s in STAGES[:i])
    assert all(v == "fresh" for k, v in states(job).items() if k != "cut")
    assert "running" not in json.loads((job / "manifest.json").read_text())
    assert not any((job / ".staging").iterdir())
