"""The cell job's tests: one small synthetic capture (saddle, 5 views, 1024x683) run to the CAM
stage once per session and copied for each test; the GRBL simulator on a real pty for the cut."""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from importlib import resources
from pathlib import Path

import pytest

CELLCTL = [sys.executable, "-m", "cellctl.cli"]
PROFILES = resources.files("cellctl.profiles")
TABLE = Path(str(PROFILES.joinpath("knife-table.toml")))
TABLE_GRBL = Path(str(PROFILES.joinpath("knife-table.grbl")))
MODBUS_TABLE = Path(str(PROFILES.joinpath("modbus_table.toml")))
SIM = {"resolution": [1024, 683], "calib_views": 5, "seed": 3,
       "edge_inset": 0}      # no edge targets: 5 views at 1024 px would not measure them (tests/flatten/test_edge_targets.py)
VIEWS = 5


def cellctl(*args: object, timeout: float = 300, check: bool = True) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run([*CELLCTL, *map(str, args)], capture_output=True, text=True, timeout=timeout)
    if check and proc.returncode != 0:
        raise AssertionError(f"cellctl {' '.join(map(str, args))} failed ({proc.returncode}): {proc.stderr[-2000:]}")
    return proc


def hashes(job: Path) -> dict[str, str]:
    """sha256 of every artefact of the finished stages, as the manifest records them."""
    man = json.loads((job / "manifest.json").read_text())
    out = {}
    for rec in man["stages"].values():
        out.update({k: v["sha256"] for k, v in (rec.get("ok") or {}).get("outputs", {}).items()})
    return out


def states(job: Path) -> dict[str, str]:
    from cellctl.cell import open_job

    return {s.name: s.state for s in open_job(job).status()}


@pytest.fixture(scope="session")
def template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A job run through cam (shared by the xdist workers through a lock on their common folder)."""
    from cellctl.cell import create_job

    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base   # this session's folder only
    root = shared / "cell-template"
    with open(shared / "cell-template.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (root / "done").exists():
            shutil.rmtree(root, ignore_errors=True)
            job = create_job(root / "job", sim="saddle", grab=VIEWS, sim_options=SIM, machine=TABLE)
            job.run(until="cam")
            (root / "done").write_text("ok")
    return root / "job"


@pytest.fixture
def job(template: Path, tmp_path: Path) -> Path:
    """A private copy of the template job (fresh through cam)."""
    dst = tmp_path / "job"
    shutil.copytree(template, dst)
    return dst


@contextlib.contextmanager
def grbl_sim(tmp: Path, time_scale: float = 20.0) -> Iterator[tuple[Path, Path]]:
    """The GRBL simulator (knife-table settings) on a pty, jogged to the work origin and zeroed
    like an operator would; yields (tty, executed-block log)."""
    tty, log = tmp / "grbl.tty", tmp / "grbl-executed.jsonl"
    sim = subprocess.Popen([*CELLCTL, "sim", "grbl", "--link", str(tty), "--time-scale", str(time_scale),
                            "--settings", str(TABLE_GRBL), "--executed-log", str(log)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(400):
            if tty.exists() or sim.poll() is not None:
                break
            time.sleep(0.05)
        assert tty.exists(), f"GRBL simulator did not start: {sim.stderr.read() if sim.stderr else ''}"
        from cellctl.profile import load_profile

        o = load_profile(TABLE).work_origin
        cellctl("machine", "jog", "--port", tty, "--machine", TABLE, "-x", o[0], "-y", o[1], "-z", o[2], "--feed", 12000)
        for _ in range(60):   # the jog may still be running at a slow time scale
            if cellctl("machine", "zero", "--port", tty, "--machine", TABLE, check=False).returncode == 0:
                break
            time.sleep(0.5)
        else:
            raise AssertionError("could not zero the simulator at the work origin")
        yield tty, log
    finally:
        sim.send_signal(signal.SIGINT)
        try:
            sim.wait(10)
        except subprocess.TimeoutExpired:
            sim.kill()
            sim.wait()


def executed_moves(log: Path) -> list[tuple[float, float, float]]:
    """End points (machine mm) of the executed feed and rapid moves, in order."""
    recs = [json.loads(x) for x in log.read_text().splitlines() if x.strip()]
    return [tuple(r["end"]) for r in recs if r["mode"] in ("G0", "G1", "G2", "G3")]


def program_ends(program: Path, origin, start=None) -> list[tuple[float, float, float]]:  # type: ignore[no-untyped-def]
    """Machine end points of the program's motion blocks (cellctl.gcode, independent of the streamer),
    run from machine position ``start`` (default: the work origin)."""
    from cellctl.gcode import Interpreter, clean_line

    it = Interpreter(position=tuple(start or origin), wcs={"G54": tuple(origin)})
    out = []
    for n, raw in enumerate(program.read_text().splitlines(), 1):
        line = clean_line(raw)
        if line:
            out += [tuple(b.end) for b in it.execute(line, n) if b.kind in ("rapid", "line", "arc")]
    return out


def program_path(program: Path, origin, start=None, step: float = 0.05):  # type: ignore[no-untyped-def]
    """Machine XY (n, 2) mm of every feed move of the program, arcs sampled every ``step`` mm of
    their length from their centres (an arc reaches past its end points), lines by their ends."""
    import math

    import numpy as np

    from cellctl.gcode import Interpreter, clean_line

    it = Interpreter(position=tuple(start or origin), wcs={"G54": tuple(origin)})
    pts = []
    for n, raw in enumerate(program.read_text().splitlines(), 1):
        line = clean_line(raw)
        for b in it.execute(line, n) if line else []:
            if b.kind == "line":
                pts += [b.start[:2], b.end[:2]]
            elif b.kind == "arc":
                assert b.plane == "G17", "the pattern is cut in the XY plane"
                (sx, sy), (ex, ey), (cx, cy) = b.start[:2], b.end[:2], b.center[:2]
                a0, a1 = math.atan2(sy - cy, sx - cx), math.atan2(ey - cy, ex - cx)
                sweep = (a1 - a0) % (2 * math.pi) if b.mode == "G3" else -((a0 - a1) % (2 * math.pi))
                if abs(sweep) < 1e-9:
                    sweep = 2 * math.pi if b.mode == "G3" else -2 * math.pi     # a full circle
                r = math.hypot(sx - cx, sy - cy)
                t = a0 + np.linspace(0.0, sweep, max(2, int(abs(sweep) * r / step) + 2))
                pts += list(np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t)]))
    return np.asarray(pts, float)


def kill_on_line(proc: subprocess.Popen, marker: str, timeout: float = 300) -> str:
    """SIGKILL ``proc`` as soon as a line of its stderr contains ``marker``; the lines read."""
    lines: list[str] = []
    t0 = time.monotonic()
    assert proc.stderr is not None
    for line in proc.stderr:
        lines.append(line)
        if marker in line:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(10)
            return "".join(lines)
        if time.monotonic() - t0 > timeout:
            break
    proc.kill()
    raise AssertionError(f"no line with {marker!r} in: {''.join(lines)[-2000:]}")


def kill_when_running(proc: subprocess.Popen, job: Path, stage: str, delay: float, timeout: float = 120) -> None:
    """SIGKILL ``proc`` ``delay`` s after the manifest says ``stage`` is running."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        with contextlib.suppress(OSError, ValueError):
            if json.loads((job / "manifest.json").read_text()).get("running", {}).get("stage") == stage:
                assert states(job)[stage] == "running"          # what `cellctl job status` shows meanwhile
                time.sleep(delay)
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait(10)
                return
        if proc.poll() is not None:
            raise AssertionError(f"the run ended before {stage} started: {proc.stderr.read() if proc.stderr else ''}")
        time.sleep(0.02)
    raise AssertionError(f"{stage} never started")
