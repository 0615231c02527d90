"""The simulator's pure parts, without a pty: settings, RX ring, status counters, homing, the controller."""

from __future__ import annotations

import pytest

from simulators.grbl import GrblController, SimConfig
from simulators.grbl.homing import homing_plan
from simulators.grbl.report import StatusCounters, StatusInputs, status_report
from simulators.grbl.rx import RxRing, classify
from simulators.grbl.settings import DEFAULTS, GrblSettings


def test_rx_ring_keeps_128_bytes_and_drops_the_rest():
    ring = RxRing(128)
    kept = [ring.put(b) for b in range(200)]
    assert kept.count(True) == 128 and ring.dropped == 72
    assert ring.available() == 0
    assert [ring.get() for _ in range(3)] == [0, 1, 2]
    assert ring.available() == 3


def test_realtime_classification():
    assert classify(ord("?")) == classify(0x18) == classify(0x85) == classify(0x9E) == "realtime"
    assert classify(0xFF) == "discard" and classify(0x98) == "discard"   # 0x98 is not a command
    assert classify(ord("G")) == classify(ord("\n")) == "buffer"


def test_settings_store_rules():
    s = GrblSettings()
    assert s.values == DEFAULTS
    assert s.store(26, 300) == 0 and s[26] == 300 % 256     # uint8_t int_value, as the firmware
    assert s.store(4, 7) == 0 and s[4] == 1                 # booleans
    assert s.store(132, 55.5) == 0 and s.max_travel()[2] == 55.5
    assert not s.within_travel((0.0, 0.0, -60.0)) and s.within_travel((-200.0, -200.0, -55.5))
    kin = s.kinematics()
    assert kin.max_rate == (500.0, 500.0, 500.0) and kin.acceleration == (10.0, 10.0, 10.0)


def test_status_counters_follow_firmware_refresh():
    counters = StatusCounters()
    inp = StatusInputs(state="Run", mpos=(0.0, 0.0, 0.0), wco=(1.0, 2.0, 3.0), busy=True,
                       spindle="S", coolant="F", spindle_speed=1000.0)
    reports = [status_report(inp, counters) for _ in range(42)]
    assert [i for i, r in enumerate(reports) if "WCO:" in r] == [0, 30]     # REPORT_WCO_REFRESH_BUSY_COUNT
    assert [i for i, r in enumerate(reports) if "Ov:" in r] == [1, 21, 41]  # REPORT_OVR_REFRESH_BUSY_COUNT
    assert reports[1].endswith("|Ov:100,100,100|A:SF>")
    wpos = status_report(StatusInputs(state="Idle", mpos=(1.0, 2.0, 3.0), wco=(1.0, 1.0, 1.0),
                                      report_mpos=False, report_buffer=True), StatusCounters(wco=5, ovr=5))
    assert wpos == "<Idle|WPos:0.000,1.000,2.000|Bf:15,128|FS:0,0>"


def test_homing_plan_times_and_pulloff():
    s = GrblSettings()
    s.store(22, 1)
    t, final = homing_plan(s, (-100.0, -50.0, -5.0))
    assert final == (-1.0, -1.0, -1.0)
    seek, feed = 500 / 60, 25 / 60
    expected = (5 / seek + 1 / seek + 1 / feed + 1 / seek + 1.0) + (100 / seek + 1 / seek + 1 / feed + 1 / seek + 1.0)
    assert t == pytest.approx(expected)


def _run(ctl: GrblController, data: bytes, seconds: float = 0.05) -> str:
    ctl.receive(data)
    ctl.step(seconds)
    return ctl.take_output().decode()


def test_controller_without_a_port():
    ctl = GrblController(SimConfig())
    assert ctl.take_output() == b"\r\nGrbl 1.1h ['$' for help]\r\n"
    assert _run(ctl, b"G1 X-1 F600\n") == "ok\r\n"
    out = _run(ctl, b"?")
    assert out.startswith("<Run|MPos:")
    ctl.step(5.0)
    assert _run(ctl, b"?").startswith("<Idle|MPos:-1.000,0.000,0.000|FS:0,0")
    assert ctl.log.records[0]["end"] == [-1.0, 0.0, 0.0]
    # real-time bytes are not buffered: a '?' in the middle of a line does not break it
    assert _run(ctl, b"G0 X-2?Y-1\n", 5.0).splitlines()[-1] == "ok"
    assert ctl.machine.position == pytest.approx((-2.0, -1.0, 0.0))


def test_controller_planner_full_blocks_the_main_loop():
    ctl = GrblController(SimConfig())
    ctl.take_output()
    out = "".join(_run(ctl, f"G1 X-{i + 1} F60\n".encode(), 0.0001) for i in range(20))
    assert out.count("ok") == 15                         # 15 planned; the 16th waits for a free block
    assert ctl.machine.free() == 0
    assert len(ctl.ring) == 4 * len("G1 X-17 F60\n")   # lines 17-20 wait in the RX buffer
    ctl.step(2.5)                                        # first move (1 mm at 1 mm/s plus ramps) done
    assert ctl.take_output().decode().count("ok") >= 1
    assert ctl.log.records[0]["end"] == [-1.0, 0.0, 0.0]


from hypothesis import HealthCheck, given, settings as hsettings, strategies as st  # noqa: E402

_ALPHABET = list(b"GXYZFIJKRNPMS$=.-0123456789 \n\r?!~()%;") + [0x18, 0x85, 0x84, 0x91, 0x9E, 0xA0, 0xFF]


@hsettings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(chunks=st.lists(st.tuples(st.lists(st.sampled_from(_ALPHABET), max_size=60), st.floats(0.0, 2.0)),
                       max_size=12),
       homing=st.booleans())
def test_controller_survives_any_byte_stream(chunks, homing):
    """Garbage on the wire never crashes the controller; every answer is a well-formed Grbl line."""
    ctl = GrblController(SimConfig(settings={22: 1, 20: 1} if homing else {}))
    for data, dt in chunks:
        ctl.receive(bytes(data))
        ctl.step(dt)
    ctl.step(5.0)
    text = ctl.take_output().decode("ascii")
    for line in text.split("\r\n"):
        assert (line == "" or line in ("ok",) or line.startswith(("error:", "ALARM:", "<", "[", ">", "$", "Grbl 1.1h"))), line
    assert ctl.settings.within_travel(ctl.machine.position) or not homing   # soft limits hold the envelope
    recs = ctl.log.records   # nothing skipped or run twice: each block starts where the last one ended
    for a, b in zip(recs, recs[1:]):
        assert max(abs(x - y) for x, y in zip(a["end"], b["start"])) < 1e-5, (a, b)


def test_override_arithmetic():
    from simulators.grbl.overrides import apply_overrides

    assert apply_overrides({0x91}, 100, 100, 100) == (110, 100, 100)
    assert apply_overrides({0x91, 0x93}, 195, 100, 100) == (200, 100, 100)      # clamped at 200 %
    assert apply_overrides({0x90, 0x92}, 150, 100, 100) == (90, 100, 100)       # reset first, then -10
    assert apply_overrides({0x95, 0x96, 0x97}, 100, 100, 100) == (100, 25, 100)  # lowest rapid wins
    assert apply_overrides({0x9B, 0x9D}, 100, 100, 15) == (100, 100, 10)        # spindle floor 10 %
    assert apply_overrides(set(), 120, 50, 80) == (120, 50, 80)


def test_spindle_stop_override_toggles_in_hold_only():
    ctl = GrblController(SimConfig())
    _run(ctl, b"M3 S800\n", 0.1)
    assert ctl.runner.spindle_flag() == "S" and ctl.runner.spindle_rpm() == 800
    _run(ctl, bytes([0x9E]))
    assert ctl.runner.spindle_flag() == "S"             # ignored outside Hold
    _run(ctl, b"!")
    _run(ctl, bytes([0x9E]))
    assert ctl.runner.spindle_flag() == "" and ctl.runner.spindle_rpm() == 0.0
    _run(ctl, bytes([0x9E]))
    assert ctl.runner.spindle_flag() == "S"             # second press restores
    _run(ctl, bytes([0x9A]))                             # +10 % spindle, clamped by $30 = 1000 rpm
    assert ctl.runner.spindle_rpm() == 880
    _run(ctl, bytes([0xA0]))
    assert ctl.interp.state.coolant == "M8" and ctl.runner.coolant_flags() == "F"


def test_door_during_a_jog_cancels_it_and_ends_in_door():
    ctl = GrblController(SimConfig())
    ctl.take_output()
    assert _run(ctl, b"$J=G91 X-50 F600\n", 0.5) == "ok\r\n"
    assert ctl.state == "Jog"
    out = _run(ctl, bytes([0x84]), 0.01)
    assert out == "[MSG:Check Door]\r\n" and ctl.state == "Jog"      # stays Jog while decelerating
    ctl.step(3.0)
    assert ctl.status_state() == "Door:0"
    assert ctl.log.records[-1]["partial"] is True and ctl.log.records[-1]["mode"] == "$J"
    _run(ctl, b"~", 0.1)
    assert ctl.status_state() == "Idle"                  # nothing left to resume, no spindle to restore
