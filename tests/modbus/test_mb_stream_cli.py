"""``cellctl stream`` as a real subprocess: ``--modbus URL`` to the Modbus cutter simulator over TCP
and RTU, and a GRBL job gated by a Modbus VFD named in the machine profile's ``[spindle]`` table.

The simulators run in this process (loopback TCP, pty pairs); the CLI is ``python -m cellctl.cli``.
Ground truth is :class:`cellctl.gcode.Interpreter` over the program. Lengths mm, times s.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from cellctl.gcode import Interpreter
from cellctl.profile import load_profile
from simulators.grbl.testing import running_simulator

ROOT = Path(__file__).resolve().parents[2]
TABLE = ROOT / "cellctl" / "profiles" / "modbus_table.toml"
MOTION = {"G0", "G1", "G2", "G3"}

# Work coordinates on the 1500 x 1500 table (G54 = its work origin): rapids, plunges, lines, both arc
# directions, a full circle, a dwell, spindle and coolant changes.
JOB = """\
G21 G90 G94 G54
G0 Z5
G0 X100 Y100
M3 S8000
G1 Z-1 F600
G1 X300 F4000
G2 X340 Y140 I0 J40
G1 Y300
G3 X300 Y340 I-40 J0
G1 X100
G1 Y100
G4 P0.2
G0 Z5
M8
G0 X700 Y700
G1 Z-1 F600
G2 X700 Y700 I50 J0 F5000
G0 Z5
M5 M9
G0 X10 Y10
"""


def cellctl(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cellctl.cli", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


def truth(text: str, start: tuple[float, float, float]) -> list[tuple[int, str, tuple[float, float, float]]]:
    """(line, G code, machine end) of every motion block, from the interpreter (G54 = the table's origin)."""
    table = load_profile(TABLE)
    interp = Interpreter(position=start, wcs={"G54": table.work_origin})
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        for b in interp.execute(line, n):
            if b.is_motion:
                out.append((b.line, b.mode, b.end))
    return out


def assert_log_matches(records: list[dict], expected: list, dwell_lines: list[int]) -> None:
    moves = [r for r in records if r["mode"] in MOTION]
    assert [(r["line"], r["mode"]) for r in moves] == [(n, m) for n, m, _ in expected]
    for r, (_, _, end) in zip(moves, expected):
        assert r["end"] == pytest.approx(end, abs=0.002), r      # the cutter's registers hold integer um
    assert [r["line"] for r in records if r["mode"] == "G4"] == dwell_lines
    for a, b in zip(records, records[1:]):
        assert b["start"] == pytest.approx(a["end"], abs=1e-9), (a, b)


@pytest.mark.parametrize("mode", ["tcp", "rtu"])
def test_stream_modbus_cli(modbus_sim, tmp_path, mode: str) -> None:
    sim = modbus_sim(mode, time_scale=100.0, machine=load_profile(TABLE))
    url = sim.url if mode == "tcp" else sim.url.split("?")[0] + "?baud=115200&id=1"
    prog, report = tmp_path / "job.nc", tmp_path / "R.json"
    prog.write_text(JOB)
    run = cellctl("stream", str(prog), "--modbus", url, "--machine", str(TABLE), "--report", str(report),
                  "--quiet")
    assert run.returncode == 0, run.stderr
    start = tuple(sim.executed[0]["start"])
    assert start == pytest.approx((0.0, 0.0, 0.0))                    # the cutter's power-up position
    assert_log_matches(sim.executed, truth(JOB, start), dwell_lines=[12])
    data = json.loads(report.read_text())
    assert data["job_state"] == "finished" and data["controller"] == "modbus"
    assert data["blocks_executed"] == data["blocks_total"] == sim.cutter.executed   # M3/M8/M5 M9 blocks too
    assert data["lines_acked"] == data["lines_total"] == len([t for t in JOB.splitlines() if t.strip()])
    assert sim.cutter.counters.rejected == 0
    assert sim.cutter.spindle == 0 and sim.cutter.aux == 0              # M5 M9 ran last


@pytest.mark.parametrize("extra,what", [(["--port", "/dev/null"], "--port"),
                                        (["--resume", "--journal", "J", "--resume-from", "3"], "--resume-from"),
                                        (["--rx-size", "1024"], "--rx-size"), (["--baud", "115200"], "--baud")])
def test_modbus_with_grbl_options_is_a_config_error(tmp_path, extra: list[str], what: str) -> None:
    """Options that do not apply to a Modbus TCP cutter are refused in one line saying why; the report
    is still written, with the refusal in it."""
    prog, report = tmp_path / "job.nc", tmp_path / "R.json"
    prog.write_text(JOB)
    if "J" in extra:
        extra = [str(tmp_path / "J") if a == "J" else a for a in extra]
        (tmp_path / "J").mkdir()
        (tmp_path / "J" / "journal.log").write_text('H {"sha256": "%s"}\n' % __import__("hashlib").sha256(
            JOB.encode()).hexdigest())
    run = cellctl("stream", str(prog), "--modbus", "tcp://127.0.0.1:1", "--machine", str(TABLE), "--report",
                  str(report), *extra, timeout=60)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "error:" in lines[0] and what in lines[0], run.stderr
    assert json.loads(report.read_text())["failure"] in lines[0]


def test_modbus_missing_program_is_one_line(tmp_path) -> None:
    report = tmp_path / "R.json"
    run = cellctl("stream", str(tmp_path / "nope.nc"), "--modbus", "tcp://127.0.0.1:1", "--report", str(report),
                  timeout=60)
    assert run.returncode == 2
    assert len(run.stderr.strip().splitlines()) == 1 and "nope.nc: no such G-code file" in run.stderr


def test_modbus_job_leaving_the_envelope_moves_nothing(modbus_sim, tmp_path) -> None:
    sim = modbus_sim("tcp", time_scale=100.0, machine=load_profile(TABLE))
    prog, report = tmp_path / "far.nc", tmp_path / "R.json"
    prog.write_text("G21 G90 G54\nG0 Z5\nG1 X100 Y100 F3000\nG1 X2000\nG1 X50\n")   # X2000: 500 mm past X max
    run = cellctl("stream", str(prog), "--modbus", sim.url, "--machine", str(TABLE), "--report", str(report),
                  "--quiet")
    assert run.returncode != 0
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "far.nc: 1 move(s) leave the machine travel: lines 4" in lines[0], run.stderr
    assert sim.cutter.counters.accepted == 0 and sim.executed == []
    data = json.loads(report.read_text())
    assert data["job_state"] == "not started" and "lines 4" in data["failure"]


def test_kill_mid_job_then_cli_resume(modbus_sim, mbkit, tmp_path) -> None:
    """SIGKILL ``cellctl stream --modbus --journal``; ``--resume`` finishes: every block once, in order."""
    sim = modbus_sim("tcp", time_scale=40.0, machine=load_profile(TABLE))
    text = "G21 G90 G94 G54\nG0 Z1\nG0 X5 Y5\nG1 Z-1 F600\n" + "".join(
        f"G1 X{5 + (k % 2) * 3} Y{5 + 0.5 * (k + 1):.1f} F3000\n" for k in range(150)) + "G0 Z5\n"
    prog, journal, report = tmp_path / "zz.nc", tmp_path / "job", tmp_path / "R.json"
    prog.write_text(text)
    base = [sys.executable, "-m", "cellctl.cli", "stream", str(prog), "--modbus", sim.url, "--machine", str(TABLE),
            "--journal", str(journal), "--report", str(report), "--quiet"]
    child = subprocess.Popen(base, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        mbkit.wait_until(lambda: sim.cutter.executed >= 40 or child.poll() is not None, 60, "40 blocks executed")
        assert child.poll() is None, f"stream ended early: {child.communicate()}"
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.communicate(timeout=10)
    expected = truth(text, (0.0, 0.0, 0.0))
    assert sim.cutter.executed < len(expected) - 10, "the job was nearly done at the kill: make it longer"
    run = subprocess.run([*base, "--resume"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert_log_matches(sim.executed, expected, dwell_lines=[])       # every block once, in order
    assert sim.cutter.counters.duplicates == 0 and sim.cutter.counters.rejected == 0
    data = json.loads(report.read_text())
    assert data["job_state"] == "finished" and "still has the job" in data["resume"]


# --- a GRBL job gated by a Modbus VFD from the machine profile's [spindle] ---------------------------

def test_grbl_stream_waits_for_the_vfd_from_the_profile(modbus_sim, mbkit, tmp_path) -> None:
    VFD_PROGRAM = mbkit.VFD_PROGRAM
    vfd_sim = modbus_sim("rtu", vfd_id=2, time_scale=1.0)          # ramp 200 Hz/s: 12,000 rpm in 1 s
    vfd_url = vfd_sim.url.split("?")[0] + "?baud=115200&id=2&timeout=0.3"
    machine = tmp_path / "vfd-machine.toml"
    machine.write_text('[machine]\nname = "GRBL + Modbus VFD"\n\n[envelope]\nx = [-200.0, 0.0]\n'
                       'y = [-200.0, 0.0]\nz = [-200.0, 0.0]\n\n'
                       f'[spindle]\nvfd = "{vfd_url}"\ntolerance = 0.02\ntimeout = 30\n')
    prog, report = tmp_path / "vfd.nc", tmp_path / "R.json"
    prog.write_text(VFD_PROGRAM)
    with running_simulator(time_scale=20.0) as grbl:
        with mbkit.sample_vfd(grbl, vfd_sim) as samples:
            run = cellctl("stream", str(prog), "--port", grbl.path, "--machine", str(machine), "--report",
                          str(report), "--quiet", "--no-estimate")
        executed = [tuple(r["end"][:2]) for r in grbl.executed if r["mode"] == "G1"]
    assert run.returncode == 0, run.stderr
    assert executed == [(-4, 0), (-8, 0), (-8, -4), (-8, -8), (-4, -8)]   # the sync lines add no motion
    data = json.loads(report.read_text())
    assert data["job_state"] == "finished" and "3 spindle changes" in data["message"], data
    assert data["lines_acked"] == len(VFD_PROGRAM.splitlines())
    mbkit.assert_spindle_gated(samples)
    assert vfd_sim.vfd.rpm == 0                                     # M5: the VFD was told to stop


def test_modbus_check_is_a_dry_run_on_the_simulator(modbus_sim, tmp_path) -> None:
    """``--check`` on a Modbus cutter moves nothing on it: the job runs on a simulator started for the
    dry run (the report says so), and the real controller is never written to."""
    sim = modbus_sim("tcp", time_scale=100.0, machine=load_profile(TABLE))
    prog, report = tmp_path / "job.nc", tmp_path / "R.json"
    prog.write_text(JOB)
    run = cellctl("stream", str(prog), "--modbus", sim.url, "--machine", str(TABLE), "--check", "--report",
                  str(report), "--quiet")
    assert run.returncode == 0, run.stderr
    assert "check mode (Modbus cutter simulator): no errors in 20 lines" in run.stderr
    data = json.loads(report.read_text())
    assert data["check"] is True and data["check_kind"] == "modbus simulator"
    assert data["dry_run_link"] != sim.url and data["dry_run_link"].startswith("tcp://127.0.0.1:")
    assert data["job_state"] == "finished" and data["blocks_executed"] == data["blocks_total"] >= 19
    assert sim.cutter.counters.accepted == 0 and sim.executed == []


def test_modbus_check_lists_every_error(tmp_path) -> None:
    """Like Grbl's $C: every line the translation refuses, each with its line; nothing is opened."""
    prog, report = tmp_path / "bad.nc", tmp_path / "R.json"
    prog.write_text("G21 G90\nG1 X-1 F100\nG1 X-2 Q3\nM0\nG1 X-3\nG5 X1\n")
    run = cellctl("stream", str(prog), "--modbus", "tcp://127.0.0.1:1", "--check", "--report", str(report))
    assert run.returncode == 1, run.stderr
    err = run.stderr
    assert f"{prog}:3: error:20" in err and f"{prog}:4: error:0" in err and f"{prog}:6: error:20" in err
    assert f"{prog}:2:" not in err and f"{prog}:5:" not in err
    assert err.strip().splitlines()[-1].endswith("check mode found 3 error(s), first at line 3")
    data = json.loads(report.read_text())
    assert [e["line"] for e in data["errors"]] == [3, 4, 6] and data["check_kind"] == "modbus simulator"
