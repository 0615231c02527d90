"""``cellctl machine`` on real firmware timing: at ``--time-scale 1`` a jog takes real seconds, as on a
Grbl 1.1h. The jog returns only once the machine is Idle again, printing the final position, and a
``zero`` right after it is accepted (not ``error:9``, G-code locked out during a jog). Commands that Grbl
locks out during Jog/Run wait for Idle (or time out, sending nothing); in Hold or Alarm they are refused
with the reason. Ground truth: the simulator's own state, position and work offset. Lengths mm."""

from __future__ import annotations

import subprocess
import time

import pytest

from cellctl.errors import ControllerAlarm, DeviceError, DeviceTimeout
from cellctl.machine import JOB_HOLD, Job, actions
from drivers.grbl.program import clean_program

from .conftest import CELLCTL, ROOT, controller

SLOW = {110: 600.0, 111: 600.0, 112: 600.0, 120: 50.0, 121: 50.0, 122: 50.0}   # mm/min, mm/s^2


def machine(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(CELLCTL + ["machine", *args], capture_output=True, text=True, cwd=ROOT, timeout=timeout)


@pytest.mark.parametrize("time_scale", [1.0, 50.0])
def test_jog_returns_at_idle_with_the_final_position_and_zero_follows(sim_factory, time_scale: float) -> None:
    sim = sim_factory(time_scale=time_scale, settings=dict(SLOW))
    t0 = time.monotonic()
    r = machine("jog", "--port", sim.path, "-x", "-6", "-y", "-2", "--feed", "600")
    took = time.monotonic() - t0
    after = sim.snapshot()                  # the simulator, read the moment the command returned
    assert r.returncode == 0, r.stderr
    assert after["state"] == "Idle" and after["mpos"] == pytest.approx((-6.0, -2.0, 0.0), abs=1e-3)
    assert "MPos -6.000,-2.000,0.000" in r.stdout and "state Idle" in r.stdout
    if time_scale == 1.0:
        assert took > 6.32 / 10.0           # 6.3 mm at 10 mm/s at best: the command waited for the motion
    r = machine("zero", "--port", sim.path, "--axes", "XY")
    assert r.returncode == 0, r.stderr     # before the fix: error:9 (G-code locked out during jog)
    assert sim.snapshot()["wco"] == pytest.approx((-6.0, -2.0, 0.0), abs=1e-3)
    r = machine("status", "--port", sim.path)
    assert r.returncode == 0 and "MPos -6.000,-2.000,0.000" in r.stdout and "WPos 0.000,0.000,0.000" in r.stdout


def test_commands_wait_for_a_jog_to_end_or_time_out_sending_nothing(sim_factory) -> None:
    sim = sim_factory(time_scale=1.0, settings=dict(SLOW))
    with controller(sim.path) as ctl:
        ctl.jog(-8.0, 0.0, 0.0, 600.0).result(5).result(5)      # accepted: it now moves for ~1 s
        ctl.wait(lambda s: s.state == "Jog", 5)
        with pytest.raises(DeviceTimeout, match=r"zero: the controller is still Jog after 0\.2 s; nothing was sent"):
            actions.zero(ctl, "X", timeout=0.2)
        assert sim.snapshot()["wco"] == pytest.approx((0.0, 0.0, 0.0))   # the G10 never went out
        snap = actions.zero(ctl, "X", timeout=20)                         # waits for Idle, then zeroes
        assert sim.snapshot()["state"] == "Idle"
        assert sim.snapshot()["wco"] == pytest.approx((-8.0, 0.0, 0.0), abs=1e-3)
        assert snap.state == "Idle" and snap.mpos == pytest.approx((-8.0, 0.0, 0.0), abs=1e-3)
        # a second jog queued while the first still moves: the command waits for Idle, then jogs
        ctl.jog(0.0, -4.0, 0.0, 600.0).result(5).result(5)
        snap = actions.jog(ctl, 0.0, -1.0, 0.0, 600.0, timeout=20)
        assert snap.mpos == pytest.approx((-8.0, -5.0, 0.0), abs=1e-3)
        assert sim.snapshot()["mpos"] == pytest.approx((-8.0, -5.0, 0.0), abs=1e-3)


def test_in_hold_commands_are_refused_with_the_reason(sim_factory) -> None:
    sim = sim_factory(time_scale=1.0, settings=dict(SLOW))
    prog = ["G21G91", "G1X-20F600"]
    with controller(sim.path) as ctl:
        ctl.start(Job(clean_program(prog), len(prog))).result(5)
        ctl.wait(lambda s: s.state == "Run", 5)
        ctl.hold().result(5)
        ctl.wait(lambda s: s.state == "Hold:0" and s.job == JOB_HOLD, 10)
        before = sim.snapshot()
        for name, call in (("zero", lambda: actions.zero(ctl, "X", 1.0)),
                           ("jog", lambda: actions.jog(ctl, 1.0, 0.0, 0.0, 300.0, 1.0))):
            with pytest.raises(DeviceError, match=rf"{name} refused: the controller is in feed hold \(Hold:0\)"):
                call()
        assert sim.snapshot()["mpos"] == before["mpos"] and sim.snapshot()["wco"] == before["wco"]
        ctl.stop().result(5)


def test_in_alarm_jog_and_zero_are_refused_and_unlock_clears_it(sim_factory) -> None:
    sim = sim_factory(time_scale=1.0, settings={**SLOW, 22: 1})     # homing enabled: Grbl boots in Alarm
    r = machine("jog", "--port", sim.path, "-x", "-1")
    assert r.returncode == 3 and "jog refused: the controller is in Alarm" in r.stderr
    assert "cellctl machine unlock" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = machine("zero", "--port", sim.path)
    assert r.returncode == 3 and "zero refused: the controller is in Alarm" in r.stderr
    assert sim.snapshot()["wco"] == pytest.approx((0.0, 0.0, 0.0)) and sim.snapshot()["state"] == "Alarm"
    r = machine("unlock", "--port", sim.path)
    assert r.returncode == 0 and "state Idle" in r.stdout, r.stderr
    assert sim.snapshot()["state"] == "Idle"
    with controller(sim.path) as ctl:
        snap = actions.jog(ctl, -1.0, 0.0, 0.0, 600.0)
    assert snap.mpos == pytest.approx((-1.0, 0.0, 0.0), abs=1e-3) and sim.snapshot()["state"] == "Idle"


def test_a_jog_past_the_travel_is_refused_before_anything_moves(sim_factory) -> None:
    sim = sim_factory(time_scale=50.0)
    r = machine("jog", "--port", sim.path, "-x", "5")        # machine space is negative: X+5 leaves it
    assert r.returncode != 0 and "jog refused: the target leaves the travel envelope (X 5.000 > 0.000" in r.stderr
    assert sim.snapshot()["mpos"] == pytest.approx((0.0, 0.0, 0.0))


def test_home_with_homing_off_is_refused_in_one_line(sim_factory) -> None:
    sim = sim_factory(time_scale=50.0)
    r = machine("home", "--port", sim.path)
    assert r.returncode != 0 and "home refused: error:5" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_reset_while_idle_keeps_the_position(sim_factory) -> None:
    sim = sim_factory(time_scale=50.0)
    assert machine("jog", "--port", sim.path, "-z", "-2", "--feed", "3000").returncode == 0
    r = machine("reset", "--port", sim.path)
    assert r.returncode == 0 and "soft reset; state Idle" in r.stdout, r.stderr
    assert sim.snapshot()["mpos"] == pytest.approx((0.0, 0.0, -2.0), abs=1e-3)


def test_alarm_during_a_jog_is_reported(sim_factory) -> None:
    """A reset mid-jog (motion lost) is ALARM:3 on Grbl: the jog call says so instead of returning."""
    sim = sim_factory(time_scale=1.0, settings=dict(SLOW))
    with controller(sim.path) as ctl:
        fut = ctl.jog(-10.0, 0.0, 0.0, 600.0).result(5)
        fut.result(5)
        ctl.wait(lambda s: s.state == "Jog", 5)
        ctl.reset().result(5)
        snap = ctl.wait(lambda s: s.state.startswith("Alarm"), 10)
        assert snap.last_alarm is not None and snap.last_alarm.code == 3
        with pytest.raises(ControllerAlarm, match="jog refused: the controller is in Alarm"):
            actions.jog(ctl, -1.0, 0.0, 0.0, 600.0)


@pytest.mark.parametrize("kind", ["grbl", "modbus"])
def test_ctrl_c_during_a_jog_stops_the_motion(sim_factory, tmp_path, kind: str) -> None:
    """Ctrl-C while ``cellctl machine jog`` waits: the jog is cancelled on the controller (GRBL 0x85,
    Modbus stop), not left running without the operator."""
    import signal

    from simulators.modbus.server import ModbusCutterSimulator, SimConfig

    if kind == "grbl":
        sim = sim_factory(time_scale=1.0, settings=dict(SLOW))
        port, where = sim.path, lambda: sim.snapshot()
    else:
        msim = ModbusCutterSimulator(SimConfig(tcp=("127.0.0.1", 0), time_scale=1.0))
        msim.start()
        port = msim.url
        where = lambda: {"state": {"idle": "Idle", "run": "Jog"}.get(msim.cutter.state, msim.cutter.state),  # noqa: E731
                         "mpos": tuple(msim.cutter.planner.position)}
    try:
        p = subprocess.Popen(CELLCTL + ["machine", "jog", "--port", port, "-x", "-60", "--feed", "600"], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 20
        while where()["mpos"][0] > -1.0 and time.monotonic() < deadline:
            time.sleep(0.05)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=20)
        assert p.returncode == 130 and "interrupted" in err, err
        deadline = time.monotonic() + 10
        while where()["state"] != "Idle" and time.monotonic() < deadline:
            time.sleep(0.05)
        x = where()["mpos"][0]
        time.sleep(0.5)
        assert where()["state"] == "Idle" and where()["mpos"][0] == x > -30.0    # stopped, far short of -60
    finally:
        if kind == "modbus":
            msim.stop()
