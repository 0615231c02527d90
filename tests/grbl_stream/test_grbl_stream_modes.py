"""Check mode, alarms, pre-flight and the `cellctl stream` command over a real pty."""

from __future__ import annotations

import json
import math
import re
import time

import pytest

from cellctl.machine import JOB_ALARM, JOB_FINISHED

from .conftest import FAST, cellctl_stream, controller, executed_blocks, expected_blocks, run_job, zigzag


def test_check_mode_lists_every_error_and_moves_nothing(sim_factory) -> None:
    sim = sim_factory(time_scale=50.0)
    prog = zigzag(300)
    prog[100] = "G5X1"            # unsupported command: error:20
    prog[200] = "G2X1Y1"          # arc with no IJK/R: error:26 or 35... whatever the firmware says
    with controller(sim.path) as ctl:
        snap = run_job(ctl, prog, check=True)
        assert snap.job == JOB_FINISHED
        assert [e.line for e in snap.errors] == [101, 201]
        assert snap.errors[0].code == 20 and snap.lines_acked == 300
        idle = ctl.wait(lambda s: s.state == "Idle", 10)      # check mode left ($C again soft-resets)
        assert idle.state == "Idle"
    assert sim.executed == []


def test_soft_limit_alarm_halts_the_job_and_is_shown_in_words(sim_factory) -> None:
    sim = sim_factory(time_scale=50.0, settings={**{110: 20000.0, 111: 20000.0, 112: 20000.0, 120: 3000.0,
                                                    121: 3000.0, 122: 3000.0}, 20: 1, 22: 1})
    # the dwell (a buffer sync) lets lines 2-4 run before line 6 is parsed: Grbl checks soft limits at
    # parse time, so without it line 6 could raise the alarm before anything moved
    prog = ["G21G90", "G53G0X-20Y-20Z-5", "G53G1X-30Y-30F3000", "G53G1X-40Y-30", "G4P0.01", "G53G1X50Y-30",
            "G53G1X-50Y-50", "G53G1X-60Y-50"]
    with controller(sim.path) as ctl:
        assert ctl.snapshot().state == "Alarm"          # homing enabled: powers up locked
        ctl.home().result(5)
        ctl.wait(lambda s: s.state == "Idle", 60)
        snap = run_job(ctl, prog)
        assert snap.job == JOB_ALARM
        assert snap.last_alarm is not None and snap.last_alarm.code == 2
        assert "travel" in snap.last_alarm.text.lower()
        time.sleep(0.3)
    # lines 2-4 ran in full (machine mm, from the G53 words), then nothing more: not line 6, nor after it
    assert [end for _, end in executed_blocks(sim.executed)] == [(-20.0, -20.0, -5.0), (-30.0, -30.0, -5.0),
                                                                 (-40.0, -30.0, -5.0)]


def zigzag_time_bounds(prog: list[str], rapid: float, accel: float) -> tuple[float, float]:
    """Bounds (s) on the machine time of a ``zigzag`` program, from its text alone (G90, G54 = -190,-190,-10,
    starting at machine 0): lower, each move at its feed (rapids at rapid x sqrt(3), the most a
    diagonal may reach with every axis at its limit) with no acceleration; upper, at rest at every
    vertex with ``accel`` (mm/s^2) and the feed capped at ``rapid`` (mm/min)."""
    pos = {"X": 190.0, "Y": 190.0, "Z": 10.0}
    feed, lo, hi = 0.0, 0.0, 0.0
    for line in prog:
        if not re.match(r"G[01](?![0-9])", line):       # motion lines (not G10, G21 ...)
            continue
        words = dict(re.findall(r"([XYZF])(-?[0-9.]+)", line))
        feed = float(words.pop("F", feed))
        end = {a: float(words.get(a, pos[a])) for a in "XYZ"}
        length = math.dist([pos[a] for a in "XYZ"], [end[a] for a in "XYZ"])
        pos = end
        fast = line.startswith("G0")
        v_max = (rapid * math.sqrt(3) if fast else feed) / 60.0
        v = (rapid if fast else min(feed, rapid)) / 60.0
        lo += length / v_max
        hi += length / v + v / accel if length >= v * v / accel else 2 * math.sqrt(length / accel)
    return lo, hi


def test_cli_streams_and_writes_the_report(sim_factory, tmp_path) -> None:
    sim = sim_factory(time_scale=50.0)
    prog = zigzag(1000)
    f = tmp_path / "part.nc"
    f.write_text("%\n(part)\n" + "\n".join(prog) + "\n%\n")
    rep = tmp_path / "report.json"
    r = cellctl_stream(str(f), "--port", sim.path, "--report", str(rep), "--journal", str(tmp_path / "j"))
    assert r.returncode == 0, r.stderr
    data = json.loads(rep.read_text())
    assert data["lines_total"] == data["lines_acked"] == 1000 and data["errors"] == [] and data["alarms"] == []
    assert data["bytes_sent"] == sum(len(p) + 1 for p in prog)
    # the estimate lies between what physics allows (every move at its feed, no acceleration) and a
    # stop at every vertex; the wall-clock run cannot beat the lower bound at the simulator's time scale
    lo, hi = zigzag_time_bounds(prog, rapid=FAST[110], accel=FAST[120])
    assert lo <= data["estimate_s"] <= hi, (lo, data["estimate_s"], hi)
    assert data["duration_s"] >= lo / 50.0
    assert data["mean_lines_per_s"] == pytest.approx(1000 / data["duration_s"], rel=0.01)
    assert "100.0%" in r.stderr and "ETA" in r.stderr
    # the controller counts received lines: $I, $$, $# of the handshake, then the program ('%' and the
    # comment are not sent)
    assert [(ln - 3, e) for ln, e in executed_blocks(sim.executed)] == expected_blocks(prog)


def test_cli_check_mode_lists_errors_with_lines_and_exits_nonzero(sim_factory, tmp_path) -> None:
    sim = sim_factory(time_scale=50.0)
    prog = zigzag(200)
    prog[49] = "G1X1Y1Q5"
    prog[149] = "G4"
    f = tmp_path / "bad.nc"
    f.write_text("\n".join(prog) + "\n")
    rep = tmp_path / "report.json"
    r = cellctl_stream(str(f), "--port", sim.path, "--check", "--report", str(rep))
    assert r.returncode != 0
    assert f"{f}:50: error:" in r.stderr and f"{f}:150: error:" in r.stderr
    assert len(r.stderr.strip().splitlines()[-1]) < 300          # one-line error at the end
    data = json.loads(rep.read_text())
    assert [e["line"] for e in data["errors"]] == [50, 150]
    assert sim.executed == []


def test_cli_preflight_envelope_refuses_before_the_first_byte(sim_factory, tmp_path) -> None:
    sim = sim_factory(time_scale=50.0)
    prog = zigzag(100)
    prog[30] = "G1X250"           # work X250 = machine X60: outside [-200, 0]
    prog[60] = "G1Y-20"
    f = tmp_path / "far.nc"
    f.write_text("\n".join(prog) + "\n")
    before = sim.snapshot()["lines_received"]
    r = cellctl_stream(str(f), "--port", sim.path, "--report", str(tmp_path / "r.json"))
    assert r.returncode != 0
    last = r.stderr.strip().splitlines()[-1]
    assert "31" in last and "61" in last and "travel" in last
    assert sim.snapshot()["lines_received"] - before <= 3      # only the $I/$$/$# handshake
    assert sim.executed == []


def test_cli_line_rate_warning(sim_factory, tmp_path) -> None:
    sim = sim_factory(time_scale=50.0)
    prog = ["G21G90", "G10L2P1X-100Y-100Z-10", "G1Z0F6000"] + [f"G1X{i * 0.05:.3f}" for i in range(1, 200)]
    f = tmp_path / "dense.nc"
    f.write_text("\n".join(prog) + "\n")
    r = cellctl_stream(str(f), "--port", sim.path)
    assert r.returncode == 0, r.stderr
    assert "lines/s" in r.stderr and "warning" in r.stderr       # 6000 mm/min over 0.05 mm = 2000 lines/s


def test_machine_command_jog_zero_status(sim_factory, tmp_path) -> None:
    import subprocess

    from .conftest import CELLCTL, ROOT
    sim = sim_factory(time_scale=50.0)

    def machine(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(CELLCTL + ["machine", *args], capture_output=True, text=True, cwd=ROOT, timeout=60)
    r = machine("jog", "--port", sim.path, "-x", "-12.5", "-y", "-3", "--feed", "2000")
    assert r.returncode == 0, r.stderr
    assert sim.snapshot()["mpos"] == pytest.approx((-12.5, -3.0, 0.0), abs=1e-3)
    r = machine("zero", "--port", sim.path, "--axes", "XY")
    assert r.returncode == 0, r.stderr
    r = machine("status", "--port", sim.path)
    assert r.returncode == 0 and "MPos -12.500,-3.000,0.000" in r.stdout and "WPos 0.000,0.000,0.000" in r.stdout
    r = machine("jog", "--port", sim.path, "-x", "5", "--feed", "0")
    assert r.returncode == 2 and "feed" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_eeprom_writes_mid_program_go_send_response_and_lose_no_byte(sim_factory) -> None:
    """While Grbl writes EEPROM its interrupts stop and arriving bytes are lost: G10 L20 / $x= must go alone."""
    sim = sim_factory(time_scale=50.0, eeprom_byte_time=0.002)
    prog = zigzag(600)
    prog[200] = "G10L20P1X5Y5"       # re-zero G54 mid-program (an EEPROM write)
    prog[400] = "$11=0.02"           # a setting (an EEPROM write)
    with controller(sim.path) as ctl:
        snap = run_job(ctl, prog)
    assert snap.job == JOB_FINISHED and snap.errors == (), snap.message
    assert sim.controller.eeprom_lost == 0 and sim.snapshot()["rx_dropped"] == 0
    assert executed_blocks(sim.executed) == expected_blocks(prog)


def test_cli_bad_input_is_one_line_and_nothing_is_written(tmp_path) -> None:
    f = tmp_path / "long.nc"
    f.write_text("G21\nG1X1F100\nG1X" + "1" * 90 + "\n")
    rep = tmp_path / "r.json"
    r = cellctl_stream(str(f), "--port", str(tmp_path / "no-such-port"), "--report", str(rep))
    assert r.returncode != 0 and f"{f}:3:" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    f.write_text("G21\nG1X1F100\n")
    r = cellctl_stream(str(f), "--port", str(tmp_path / "no-such-port"))
    assert r.returncode == 3 and "cannot open port" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = cellctl_stream(str(tmp_path / "missing.nc"), "--port", "x")
    assert r.returncode == 2 and "missing.nc" in r.stderr
    r = cellctl_stream(str(f), "--port", "x", "--resume")
    assert r.returncode == 2 and "--journal" in r.stderr


def test_cli_link_lost_keeps_report_and_journal(sim_factory, tmp_path) -> None:
    from cellctl.job.journal import read_journal
    sim = sim_factory(time_scale=50.0, faults={"close_after_lines": 500})
    prog = zigzag(1500)
    f = tmp_path / "p.nc"
    f.write_text("\n".join(prog) + "\n")
    rep = tmp_path / "r.json"
    r = cellctl_stream(str(f), "--port", sim.path, "--report", str(rep), "--journal", str(tmp_path / "j"))
    assert r.returncode == 3
    last = r.stderr.strip().splitlines()[-1]
    assert "link lost" in last and "--resume" in last
    data = json.loads(rep.read_text())
    assert data["job_state"] == "link lost" and 0 < data["lines_acked"] <= 500 - 3   # 3 handshake lines
    s = read_journal(tmp_path / "j")
    assert s.ended == "link lost" and s.last_acked == data["last_line"] and s.last_sent >= s.last_acked


def test_check_run_journal_cannot_be_resumed(sim_factory, tmp_path) -> None:
    sim = sim_factory(time_scale=50.0)
    f = tmp_path / "p.nc"
    f.write_text("\n".join(zigzag(50)) + "\n")
    r = cellctl_stream(str(f), "--port", sim.path, "--check", "--journal", str(tmp_path / "j"))
    assert r.returncode == 0, r.stderr
    r = cellctl_stream(str(f), "--port", sim.path, "--journal", str(tmp_path / "j"), "--resume")
    assert r.returncode != 0 and "--check run" in r.stderr
    assert sim.executed == []
