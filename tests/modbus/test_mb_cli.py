"""``cellctl sim modbus`` as a separate process, streamed to by the job runner over TCP and RTU."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def start_sim(*args: str) -> tuple[subprocess.Popen, str]:
    p = subprocess.Popen([sys.executable, "-m", "cellctl.cli", "sim", "modbus", *args], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout is not None
    url = p.stdout.readline().strip()
    if not url:
        p.wait(10)
        raise AssertionError(f"simulator did not start: {p.stderr.read() if p.stderr else ''}")
    return p, url


def stop_sim(p: subprocess.Popen) -> str:
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=20)
    assert p.returncode == 0, err
    return err


@pytest.mark.parametrize("mode", ["tcp", "rtu"])
def test_cli_simulator_and_job_runner(tmp_path, mbkit, mode: str) -> None:
    log = tmp_path / "executed.jsonl"
    where = ["--tcp", "127.0.0.1:0"] if mode == "tcp" else ["--rtu", str(tmp_path / "cutter"), "--baud", "115200"]
    sim, url = start_sim(*where, "--time-scale", "100", "--executed-log", str(log))
    assert url.startswith(f"{mode}://")
    try:
        prog = tmp_path / "job.nc"
        prog.write_text(mbkit.PROGRAM)
        report = tmp_path / "report.json"
        run = subprocess.run([sys.executable, "-m", "cellctl.cli", "stream", str(prog), "--modbus", url,
                              "--report", str(report), "--quiet"], cwd=ROOT, capture_output=True, text=True,
                             timeout=120)
        assert run.returncode == 0, run.stderr
    finally:
        err = stop_sim(sim)
    assert "blocks executed" in err
    records = [json.loads(line) for line in log.read_text().splitlines()]
    mbkit.assert_log_matches(records, mbkit.truth())       # truth: the interpreter over the program text
    data = json.loads(report.read_text())
    assert data["job_state"] == "finished" and data["blocks_executed"] == data["blocks_total"]


@pytest.mark.parametrize("args,message", [
    (["--tcp", "127.0.0.1:0", "--time-scale", "0"], "--time-scale must be positive"),
    (["--tcp", "127.0.0.1:0", "--profile", "/nonexistent/map.toml"], "cannot read Modbus register map"),
    (["--tcp", "127.0.0.1:0", "--stall-after", "5"], "--stall-after N:T"),
])
def test_cli_bad_arguments_are_one_line(capsys, args: list[str], message: str) -> None:
    from cellctl.cli import main

    assert main(["sim", "modbus", *args]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and lines[0].startswith("cellctl sim: error:")


def test_job_runner_errors_are_one_line(tmp_path) -> None:
    prog = tmp_path / "bad.nc"
    prog.write_text("G0 X10\nG1 X20 Q3 F100\n")
    p = subprocess.run([sys.executable, "-m", "cellctl.cli", "stream", str(prog), "--modbus", "tcp://127.0.0.1:9"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert p.returncode != 0
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cellctl stream: error:") and "127.0.0.1:9" in lines[0]
