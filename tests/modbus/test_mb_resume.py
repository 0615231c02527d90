"""Kill the streaming process mid-job, then ``--resume``: nothing lost, nothing executed twice."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from cellctl.job.journal import read_journal
from cellctl.modbus_profiles import load_regmap
from drivers.modbus.link import ModbusLink
from drivers.modbus.streamer import ModbusStreamer

RMAP = load_regmap()
ROOT = Path(__file__).resolve().parents[2]


def zigzag(n: int) -> str:
    out = ["G21 G90 G54", "G0 Z1", "G0 X5 Y5", "M3 S8000", "G1 Z-1 F600"]
    for k in range(n):
        out.append(f"G1 X{5 + (k % 2) * 3} Y{5 + 0.5 * (k + 1):.1f} F3000")
    out += ["G0 Z5", "M5"]
    return "\n".join(out) + "\n"


def streamer_process(prog: Path, url: str, journal: Path, report: Path, resume: bool = False) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "cellctl.cli", "stream", str(prog), "--modbus", url, "--journal", str(journal),
           "--report", str(report), "--quiet"] + (["--resume"] if resume else [])
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("after_kill", ["controller-keeps-running", "controller-stopped", "controller-restarted"])
def test_kill_mid_job_then_resume(modbus_sim, mbkit, tmp_path, after_kill: str) -> None:
    sim = modbus_sim("tcp", time_scale=40.0)
    text = zigzag(150)
    prog_file = tmp_path / "zigzag.nc"
    prog_file.write_text(text)
    expected = mbkit.truth(text)          # from the G-code interpreter, not the driver's translation
    journal, report = tmp_path / "job", tmp_path / "report.json"
    child = streamer_process(prog_file, sim.url, journal, report)
    try:
        mbkit.wait_until(lambda: sim.cutter.executed >= 40 or child.poll() is not None, 60, "40 blocks executed")
        assert child.poll() is None, f"streamer ended early: {child.communicate()}"
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait(10)
    at_kill = sim.cutter.executed
    assert at_kill < len(expected) - RMAP.slots, "the job was nearly done at the kill: make it longer"
    summary = read_journal(journal)
    assert summary.ended is None and 0 < summary.last_acked   # the journal saw part of the job, no END
    old = sim
    if after_kill == "controller-stopped":
        link = ModbusLink(sim.url)
        ModbusStreamer(link, RMAP, []).command("stop")
        link.close()
        mbkit.wait_until(lambda: sim.cutter.state == "idle", 10, "the controller to stop")
    elif after_kill == "controller-restarted":      # power cycle: a new controller, tool back at 0, 0, 0
        old.stop()
        sim = modbus_sim("tcp", time_scale=40.0)
    resumed = streamer_process(prog_file, sim.url, journal, report, resume=True)
    out, err = resumed.communicate(timeout=120)
    assert resumed.returncode == 0, err
    data = json.loads(report.read_text())
    assert data["job_state"] == "finished"
    assert sim.cutter.counters.rejected == 0
    if after_kill == "controller-restarted":
        before, after = old.executed, sim.executed
        assert "lost the job" in data["resume"] and "re-entering" in data["resume"]
        # re-entry: up to at least safe Z (work Z 5 = machine -5), over, then down at the plunge feed
        up, over, down = sim.executed[:3]
        assert up["end"][2] == pytest.approx(max(-5.0, up["start"][2])) and up["mode"] == "G0"
        assert over["mode"] == "G0" and over["end"][2] == up["end"][2]
        assert over["end"][:2] == pytest.approx(down["end"][:2]) and down["mode"] == "G1" and down["feed"] == 200.0
        rest = after[3:]
        mbkit.assert_log_matches(rest, expected[len(expected) - len(rest):])   # the rest of the job, in order
        mbkit.assert_log_matches(before, expected[:len(before)])
        overlap = len(before) + len(rest) - len(expected)
        # nothing lost; what ran again is only what the old controller executed after the journal's last
        # record (a few blocks: the journal is flushed every service slice, 30 ms)
        assert 0 <= overlap <= RMAP.slots
    else:
        # every block once, in order (a stopped controller cut one short: the resent one starts there)
        mbkit.assert_log_matches(sim.executed, expected, continuous=after_kill != "controller-stopped")
    if after_kill == "controller-keeps-running":
        assert "still has the job" in data["resume"]
        mbkit.assert_continuous(sim.executed)
        assert sim.cutter.counters.duplicates == 0                  # nothing was sent twice
    else:
        assert "resending from block" in data["resume"]
    final = read_journal(journal)
    assert final.ended == "finished" and final.resumes == 1 and final.last_acked == max(n for n, _ in mbkit.program_lines(text))
