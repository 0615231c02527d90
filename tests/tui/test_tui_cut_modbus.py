"""The Cut screen against the Modbus cutter simulator (a real pymodbus server on 127.0.0.1).

What ran is read from the simulator's executed-block records, never from the UI.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from cellctl.profile import Envelope, load_profile
from simulators.modbus.server import ModbusCutterSimulator, SimConfig
from tests.tui.tuikit import machine_app, status_text, until

# work coordinates; G54 = the profile's work origin (-200, -200, -10) machine mm
ZIGZAG = "G21 G90 G54\n" + "".join(f"G1 X{10 + 40 * (i % 2)} Y{2 * i} F1200\n" for i in range(1, 31))


def _sim(tcp_port: int = 0, **kw):  # type: ignore[no-untyped-def]
    sim = ModbusCutterSimulator(SimConfig(tcp=("127.0.0.1", tcp_port), **kw))
    return sim, sim.start()


def _executed(sim) -> list[dict]:  # type: ignore[no-untyped-def]
    return [r for r in sim.cutter.executed_records if r["mode"] in ("G0", "G1", "G2", "G3")]


async def test_modbus_start_hold_resume_stop(tmp_path: Path) -> None:
    prog = tmp_path / "zigzag.nc"
    prog.write_text(ZIGZAG)
    sim, url = _sim(time_scale=3.0)
    try:
        app, ctl = machine_app(url, program=prog, kind="Modbus")
        async with app.run_test() as pilot:
            await until(pilot, lambda: app.connected and ctl.snapshot().state == "Idle")
            await pilot.pause(0.3)
            assert "Modbus" in status_text(app)
            await pilot.press("d")      # no check mode on a Modbus controller: a dry run on the simulator
            await until(pilot, lambda: "passed (modbus simulator" in app.message, what="dry run")
            await pilot.press("s", "y")
            await until(pilot, lambda: ctl.snapshot().state == "Run", what="running")
            await pilot.press("space")
            await until(pilot, lambda: ctl.snapshot().state.startswith("Hold"), what="held")
            await until(pilot, lambda: ctl.snapshot().state == "Hold:0", what="stopped in hold")
            held = ctl.snapshot().mpos
            await pilot.pause(0.5)
            assert ctl.snapshot().mpos == held
            await pilot.press("r")
            await until(pilot, lambda: len(_executed(sim)) >= 3, what="three blocks")
            await pilot.press("x")
            await until(pilot, lambda: ctl.snapshot().job == "stopped", what="stopped")
            await pilot.pause(0.3)
            n_stop = len(_executed(sim))
            await pilot.pause(1.5)
            assert len(_executed(sim)) == n_stop < 30
            await pilot.press("q")
    finally:
        sim.stop()
    ends = [tuple(round(v, 3) for v in r["end"][:2]) for r in _executed(sim)]
    expected = [(-200 + 10 + 40 * (i % 2), -200 + 2 * i) for i in range(1, 31)]
    assert ends == [tuple(map(float, e)) for e in expected[:len(ends)]]   # in order, none skipped


async def test_modbus_alarm_and_lost_link_lock_until_rearm(tmp_path: Path) -> None:
    """The cutter alarms on a block outside its own (smaller) envelope; then the controller goes away
    (power off) and comes back: nothing moves until the operator re-arms."""
    prog = tmp_path / "zigzag.nc"
    prog.write_text(ZIGZAG)
    small = replace(load_profile(), envelope=Envelope((-200.0, -170.0), (-200.0, 0.0), (-200.0, 0.0)))
    sim, url = _sim(time_scale=20.0, machine=small)
    try:
        app, ctl = machine_app(url + ("&" if "?" in url else "?") + "timeout=0.3", program=prog, kind="Modbus")
        async with app.run_test() as pilot:
            await until(pilot, lambda: app.connected and ctl.snapshot().state == "Idle")
            await pilot.press("d")
            await until(pilot, lambda: "passed (modbus simulator" in app.message)
            await pilot.press("s", "y")
            await until(pilot, lambda: ctl.snapshot().state == "Alarm", what="alarm")   # X -150 > -170
            await pilot.pause(0.3)
            assert "ALARM" in status_text(app) and "re-arm (a)" in status_text(app)
            n = len(_executed(sim))
            await pilot.press("left")
            await pilot.pause(0.3)
            assert "re-arm (a)" in app.message and len(_executed(sim)) == n
            await pilot.press("a")
            await until(pilot, lambda: ctl.snapshot().state == "Idle", what="alarm cleared")
            await pilot.pause(0.3)
            assert "ALARM" not in status_text(app)
            sim.stop()                                # the controller is switched off
            await until(pilot, lambda: ctl.snapshot().link == "link lost", what="link lost", timeout=30)
            await pilot.pause(0.3)
            assert "LINK LOST" in status_text(app)
            port = int(url.rsplit(":", 1)[1].split("?")[0].split("/")[0])
            sim, _ = _sim(time_scale=20.0, tcp_port=port)  # and on again
            await pilot.press("left")
            await pilot.pause(0.5)
            assert "re-arm (a)" in app.message and sim.cutter.executed_records == []
            await pilot.press("a")
            await until(pilot, lambda: ctl.snapshot().link == "connected", what="reconnected")
            await pilot.pause(0.3)
            before = len(sim.cutter.executed_records)
            x0 = ctl.snapshot().mpos[0]  # type: ignore[index]
            await pilot.press("left")                 # jog -1 mm X after the re-arm
            await until(pilot, lambda: len(sim.cutter.executed_records) > before, what="jog")
            assert abs(sim.cutter.executed_records[-1]["end"][0] - (x0 - 1.0)) < 1e-3
            await pilot.press("q")
    finally:
        sim.stop()
