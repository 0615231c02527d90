"""``cellctl machine`` against the Modbus cutter simulator (loopback TCP) at ``--time-scale 1`` and fast:
a jog returns once the cutter is idle again, at its final position; zero stores the work origin in the
machine profile, and the next job runs from it; a command during a jog waits; home is refused with the
reason (the register map has no homing command). Ground truth: the simulator's position, state and
executed-block log. Lengths mm."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cellctl.errors import DeviceTimeout, EnvelopeError
from cellctl.machine import MachineController, actions
from cellctl.machine.factory import open_backend
from cellctl.profile import load_profile

ROOT = Path(__file__).resolve().parents[2]
TABLE = ROOT / "cellctl" / "profiles" / "modbus_table.toml"


def machine(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cellctl.cli", "machine", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)


@pytest.mark.parametrize("time_scale", [1.0, 50.0])
def test_jog_zero_then_a_job_runs_from_the_new_zero(modbus_sim, tmp_path, time_scale: float) -> None:
    profile = tmp_path / "table.toml"
    shutil.copy(TABLE, profile)
    sim = modbus_sim("tcp", time_scale=time_scale, machine=load_profile(TABLE))
    t0 = time.monotonic()
    r = machine("jog", "--port", sim.url, "--machine", str(profile), "-x", "-300", "-y", "-200", "--feed", "6000")
    took = time.monotonic() - t0
    assert r.returncode == 0, r.stderr
    assert sim.cutter.state == "idle" and tuple(sim.cutter.planner.position) == pytest.approx((-300.0, -200.0, 0.0), abs=1e-3)
    assert "MPos -300.000,-200.000,0.000" in r.stdout and "state Idle" in r.stdout
    if time_scale == 1.0:
        assert took > 360.0 / 100.0        # 360 mm at 100 mm/s at best: the command waited for the motion
    r = machine("zero", "--port", sim.url, "--machine", str(profile), "--axes", "XY")
    assert r.returncode == 0 and "WPos 0.000,0.000," in r.stdout, r.stderr
    assert load_profile(profile).work_origin == pytest.approx((-300.0, -200.0, -20.0))
    assert "controller = \"modbus\"" in profile.read_text()          # the rest of the profile is kept
    r = machine("status", "--port", sim.url, "--machine", str(profile))
    assert r.returncode == 0 and "Idle  MPos -300.000,-200.000,0.000  WPos 0.000,0.000,20.000" in r.stdout
    prog = tmp_path / "p.nc"
    prog.write_text("G21 G90 G54\nG0 X10 Y5 Z0\n")
    # the machine comes from the profile alone: its controller = "modbus" and its port
    profile.write_text(profile.read_text().replace('port = "tcp://127.0.0.1:5020"', f'port = "{sim.url}"'))
    run = subprocess.run([sys.executable, "-m", "cellctl.cli", "stream", str(prog), "--machine", str(profile),
                          "--quiet"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert sim.executed[-1]["end"] == pytest.approx([-290.0, -195.0, -20.0], abs=1e-3)   # G54 = the new zero


def test_unlock_reset_and_home_say_what_they_did(modbus_sim) -> None:
    sim = modbus_sim("tcp", time_scale=50.0, machine=load_profile(TABLE))
    r = machine("unlock", "--port", sim.url, "--machine", str(TABLE))
    assert r.returncode == 0 and "unlock ok; state Idle" in r.stdout, r.stderr
    assert sim.cutter.counters.commands == ["reset_alarm"]
    r = machine("reset", "--port", sim.url, "--machine", str(TABLE))
    assert r.returncode == 0 and "state Idle" in r.stdout, r.stderr
    assert sim.cutter.counters.commands == ["reset_alarm", "stop", "reset_alarm"]
    r = machine("home", "--port", sim.url, "--machine", str(TABLE))
    assert r.returncode == 3 and "has no homing command" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = machine("jog", "--port", sim.url, "--machine", str(TABLE), "-x", "10")
    assert r.returncode != 0 and "jog refused: the target leaves the travel envelope (X 10.000 > 0.000" in r.stderr
    assert sim.cutter.counters.accepted == 0


def test_zero_waits_for_a_jog_and_a_jog_is_held_and_stopped(modbus_sim, tmp_path) -> None:
    profile = tmp_path / "table.toml"
    shutil.copy(TABLE, profile)
    sim = modbus_sim("tcp", time_scale=1.0, machine=load_profile(TABLE))
    with MachineController(open_backend(load_profile(profile), url=sim.url)) as ctl:
        ctl.jog(-150.0, 0.0, 0.0, 6000.0).result(5)                 # ~1.6 s of motion
        ctl.wait(lambda s: s.state == "Run", 5)
        with pytest.raises(DeviceTimeout, match=r"zero: the controller is still Run after 0\.2 s; nothing was sent"):
            actions.zero(ctl, "X", timeout=0.2)
        assert load_profile(profile).work_origin == load_profile(TABLE).work_origin
        snap = actions.zero(ctl, "X", timeout=20)
        assert sim.cutter.state == "idle" and snap.mpos == pytest.approx((-150.0, 0.0, 0.0), abs=1e-3)
        assert load_profile(profile).work_origin[0] == pytest.approx(-150.0)
        # a jog reaches its stop while it moves: the controller thread is not blocked by it
        fut = ctl.jog(0.0, -300.0, 0.0, 3000.0).result(5)
        ctl.wait(lambda s: s.state == "Run" and s.mpos is not None and s.mpos[1] < -5.0, 10)
        ctl.jog_cancel().result(5)
        assert fut.result(10) == "stopped"
        y = tuple(sim.cutter.planner.position)[1]
        assert -300.0 < y < -5.0 and sim.cutter.state == "idle"
        with pytest.raises(EnvelopeError):
            actions.jog(ctl, 0.0, 0.0, 5.0, 600.0)
