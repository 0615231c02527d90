"""``cellctl tui --sim`` driven inside tmux like a person would: keys with send-keys, the screen read
with capture-pane. Every stage is run, then a dry run and a real cut on the GRBL simulator; what the
simulator executed (its executed-block log) is compared with the program read by cellctl.gcode.
The Makefile installs tmux (make sysdeps); without it this test fails, it does not skip."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cellctl.gcode import Interpreter, clean_line
from cellctl.profile import load_profile

ROOT = Path(__file__).resolve().parents[2]   # the checkout: the pane runs the cellctl found here


class Tmux:
    def __init__(self, tmp: Path, cmd: list[str], env: dict[str, str]) -> None:
        self.sock = f"cellctl-tui-{os.getpid()}"
        self.name = "tui"
        # the pane stays after the program ends, showing its exit status (and a traceback, were there one)
        # (COLUMNS / LINES from the test's environment would override the pane's size)
        shell = ("env -u COLUMNS -u LINES " + " ".join(f"{k}={v}" for k, v in env.items()) + " " + " ".join(cmd)
                 + "; echo EXITED $?; sleep 600")
        self._tmux("new-session", "-d", "-s", self.name, "-x", "132", "-y", "42", "-c", str(ROOT), shell)
        self._tmux("set-option", "-t", self.name, "window-size", "manual")
        self._tmux("resize-window", "-t", self.name, "-x", "132", "-y", "42")

    def _tmux(self, *args: str) -> str:
        return subprocess.run(["tmux", "-L", self.sock, *args], capture_output=True, text=True, timeout=10).stdout

    def keys(self, *keys: str) -> None:
        for k in keys:
            self._tmux("send-keys", "-t", self.name, k)
            time.sleep(0.15)

    def screen(self) -> str:
        return self._tmux("capture-pane", "-p", "-t", self.name)

    def wait_for(self, text: str, timeout: float) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            shown = self.screen()
            if text in shown:
                return shown
            time.sleep(0.25)
        raise AssertionError(f"{text!r} not on the screen within {timeout} s; the screen:\n{self.screen()}")

    def kill(self) -> None:
        self._tmux("kill-server")


def _program_ends(program: Path, origin: tuple[float, float, float]) -> list[tuple[float, ...]]:
    """Machine end points (mm) of the program's moves, read by cellctl.gcode from power-up (0, 0, 0)."""
    it = Interpreter(position=(0.0, 0.0, 0.0), wcs={"G54": origin})
    ends: list[tuple[float, ...]] = []
    for n, raw in enumerate(program.read_text().splitlines(), 1):
        line = clean_line(raw)
        if line:
            ends += [tuple(b.end) for b in it.execute(line, n) if b.kind in ("rapid", "line", "arc")]
    return ends


@pytest.mark.slow
def test_tui_sim_in_tmux_runs_every_stage_and_cuts(tmp_path: Path) -> None:
    if shutil.which("tmux") is None:
        pytest.fail("tmux is not installed: run `make sysdeps` (apt-get install tmux)")
    env = {"TMPDIR": str(tmp_path), "CELLCTL_TUI_PICTURES": "halfcell", "TERM": "xterm-256color",
           "PYTHONPATH": os.environ.get("PYTHONPATH", "")}
    keep = tmp_path / "try"
    cmd = [sys.executable, "-m", "cellctl.cli", "tui", "--sim", "saddle", "--sim-views", "5",
           "--sim-resolution", "1024x683", "--sim-dir", str(keep)]
    t = Tmux(tmp_path, cmd, env)
    try:
        t.wait_for("n run next", 120)                         # the Job screen and its footer
        t.wait_for("link connected", 30)
        t.keys("e")                                           # run to the end: import .. cam
        t.wait_for("run to the end: done", 400)
        shown = t.screen()
        for stage in ("import", "calibrate", "reconstruct", "model", "flatten", "cam"):
            assert any(stage in ln and "fresh" in ln for ln in shown.splitlines()), shown
        job = keep / "job"
        cam = json.loads((job / "calibrate" / "camera.json").read_text())
        t.keys("2")
        assert f"{cam['rms_px']:.4g}" in t.wait_for("calibration", 10)          # camera.json's RMS
        t1 = json.loads((job / "reconstruct" / "report.json").read_text())["table1"]
        t.keys("3")
        shown = t.wait_for("Table 1", 10)
        assert " ".join(f"{v:.3f}" for v in t1["Average"][:3]) in " ".join(shown.split())   # report.json's Table 1
        rows = json.loads((job / "flatten" / "flatten.json").read_text())["iterations"]
        t.keys("4")
        shown = t.wait_for("Table 2", 10)
        assert f"{rows[-1]['total']:.4f}" in shown and f"{rows[0]['total']:.4f}" in shown
        cut_mm = json.loads((job / "manifest.json").read_text())["stages"]["cam"]["ok"]["figures"]["cut_length_mm"]
        t.keys("5")
        shown = t.wait_for("feed travel", 10)
        line = next(ln for ln in shown.splitlines() if "feed travel" in ln)
        feed_mm = float(line.split("feed travel")[1].split()[0])
        assert cut_mm <= feed_mm <= 1.05 * cut_mm, line   # CAM's own cut length, plus leads and plunges
        t.keys("6")
        t.wait_for("d dry run", 10)
        t.keys("s")                                           # no dry run yet: refused
        t.wait_for("needs a passed dry run", 10)
        t.keys("d")
        shown = t.wait_for("dry run of pattern.nc: ", 60)
        if "the cut stage is not built yet" in shown:   # main before the cell's cut stage is merged
            pytest.xfail("the cell's cut stage is not in this build (cellctl/cell/steps/cut.py placeholder)")
        t.wait_for("dry run of pattern.nc: passed", 60)
        t.keys("s")
        t.wait_for("REAL cut", 10)
        t.keys("y")
        t.wait_for("cut of pattern.nc finished", 300)
        t.keys("q")
        t.wait_for("EXITED 0", 15)
    finally:
        t.kill()
    recs = [json.loads(x) for x in (keep / "executed.jsonl").read_text().splitlines() if x.strip()]
    moves = [r["end"] for r in recs if r["mode"] in ("G0", "G1", "G2", "G3")]
    origin = load_profile(keep / "job" / "machine.toml").work_origin
    expected = _program_ends(keep / "job" / "cam" / "pattern.nc", origin)
    assert len(expected) > 10 and len(moves) == len(expected)
    worst = max(abs(a - b) for m, e in zip(moves, expected) for a, b in zip(m, e))
    assert worst < 0.002, f"an executed end is {worst:.4f} mm from the program's"   # Grbl's position resolution


@pytest.mark.slow
def test_tui_sim_modbus_in_tmux_jogs_the_modbus_cutter(tmp_path: Path) -> None:
    """``--sim --modbus``: the Modbus cutter simulator behind the Cut screen; one jog key is one move."""
    if shutil.which("tmux") is None:
        pytest.fail("tmux is not installed: run `make sysdeps` (apt-get install tmux)")
    keep = tmp_path / "try"
    env = {"CELLCTL_TUI_PICTURES": "halfcell", "TERM": "xterm-256color", "PYTHONPATH": os.environ.get("PYTHONPATH", "")}
    cmd = [sys.executable, "-m", "cellctl.cli", "tui", "--sim", "saddle", "--modbus", "--sim-views", "5",
           "--sim-resolution", "640x427", "--sim-dir", str(keep)]
    t = Tmux(tmp_path, cmd, env)
    try:
        t.wait_for("Modbus Idle  link connected", 120)
        t.keys("6")
        t.wait_for("d dry run", 10)
        t.keys("Left")                                        # jog X- by the 1 mm step
        end = time.monotonic() + 30
        log = keep / "executed.jsonl"
        while time.monotonic() < end and not (log.is_file() and log.read_text().strip()):
            time.sleep(0.2)
        t.keys("q")
        t.wait_for("EXITED 0", 15)
    finally:
        t.kill()
    recs = [json.loads(x) for x in log.read_text().splitlines() if x.strip()]
    assert len(recs) == 1, recs
    (x0, y0, z0), (x1, y1, z1) = recs[0]["start"], recs[0]["end"]
    assert (round(x1 - x0, 3), round(y1 - y0, 3), round(z1 - z0, 3)) == (-1.0, 0.0, 0.0)
