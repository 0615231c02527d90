"""Motion, flow control and alarms of the simulator, checked against ground truth over a real pty."""

from __future__ import annotations

import json
import re
import time

import pytest


def _mpos(report: str) -> tuple[float, float, float]:
    m = re.search(r"MPos:(-?[\d.]+),(-?[\d.]+),(-?[\d.]+)", report)
    assert m, report
    return tuple(float(v) for v in m.groups())  # type: ignore[return-value]


def _wait_state(c, prefix: str, timeout: float = 20.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        r = c.status()
        if r.startswith("<" + prefix):
            return r
        time.sleep(0.01)
    raise AssertionError(f"state {prefix} not reached; last {r}")


def test_executed_log_equals_program(grbl_sim, connect, tmp_path):
    log = tmp_path / "exec.jsonl"
    sim = grbl_sim(time_scale=50, executed_log=log)
    c = connect(sim)
    program = [
        "G21 G90 G17",          # 1
        "G0 X-10 Y-10",         # 2
        "G1 X-20 F500",         # 3
        "G2 X-30 Y-10 I-5 J0",  # 4  half circle below? (CW from -20 to -30 around -25)
        "G3 X-20 Y-10 I5 J0",   # 5
        "G92 X0 Y0",            # 6  work zero here: wco = (-20, -10, 0)
        "G1 X5 Y-2.5 Z-1",      # 7  machine (-15, -12.5, -1)
        "N120 G0 Z0",           # 8  the N word is the line id
        "G4 P0.2",              # 9
    ]
    resp = [c.command(line)[-1] for line in program]
    assert resp == ["ok"] * len(program)
    _wait_state(c, "Idle")
    got = sim.executed
    expected = [
        (2, [0, 0, 0], [-10, -10, 0], "G0", 0.0, [0, 0, 0]),
        (3, [-10, -10, 0], [-20, -10, 0], "G1", 500.0, [0, 0, 0]),
        (4, [-20, -10, 0], [-30, -10, 0], "G2", 500.0, [0, 0, 0]),
        (5, [-30, -10, 0], [-20, -10, 0], "G3", 500.0, [0, 0, 0]),
        (7, [-20, -10, 0], [-15, -12.5, -1], "G1", 500.0, [-20, -10, 0]),
        (120, [-15, -12.5, -1], [-15, -12.5, 0], "G0", 0.0, [-20, -10, 0]),
        (9, [-15, -12.5, 0], [-15, -12.5, 0], "G4", 0.0, [-20, -10, 0]),
    ]
    assert len(got) == len(expected)
    for rec, (line, start, end, mode, feed, wco) in zip(got, expected):
        assert rec["line"] == line and rec["mode"] == mode and rec["feed"] == feed
        assert rec["start"] == pytest.approx(start, abs=1e-6)
        assert rec["end"] == pytest.approx(end, abs=1e-6)
        assert rec["wco"] == pytest.approx(wco, abs=1e-6)
        assert "partial" not in rec
    file_records = [json.loads(x) for x in log.read_text().splitlines()]
    assert file_records == got
    assert _mpos(c.status()) == pytest.approx((-15, -12.5, 0), abs=1e-3)


def test_character_counting_stream_is_throttled_by_oks(grbl_sim, connect, stream):
    sim = grbl_sim(time_scale=200)
    c = connect(sim)
    lines = ["G1 F3000"] + [f"X{-0.5 * (i % 40) - 0.5:.3f} Y{-0.25 * (i % 17) - 0.25:.3f}" for i in range(299)]
    responses = stream(c, lines)
    assert responses == ["ok"] * len(lines)
    _wait_state(c, "Idle", 60)
    snap = sim.snapshot()
    assert snap["rx_dropped"] == 0
    ex = sim.executed
    # every line that moves is logged once, in order, ending where the program says
    moving = [(i + 1, ln) for i, ln in enumerate(lines)][1:]
    assert [r["line"] for r in ex] == [n for n, _ in moving if ex and True][: len(ex)]
    for rec, (n, ln) in zip(ex, moving):
        x, y = re.match(r"X(-?[\d.]+) Y(-?[\d.]+)", ln).groups()  # type: ignore[union-attr]
        assert rec["end"][:2] == pytest.approx([float(x), float(y)], abs=1e-6)
    assert len(ex) == len([1 for k in range(1, len(moving)) if moving[k][1] != moving[k - 1][1]]) + 1


def test_rx_overflow_drops_bytes_and_corrupts_lines(grbl_sim, connect):
    sim = grbl_sim(time_scale=1)
    c = connect(sim)
    assert c.command("G1 X-10 F60") == ["ok"]            # 10 s: keeps the planner busy
    for i in range(14):
        assert c.command(f"X{-10.1 - 0.1 * i:.1f}") == ["ok"]
    c.write("X-3.0\n")                                  # 16th block: planner full, no ok yet
    time.sleep(0.05)
    assert c.readline(timeout=0.1) is None
    burst = b"".join(f"X-{11 + i % 9}.5F99\n".encode() for i in range(20))   # 20 x 10 bytes, no waiting
    assert len(burst) == 200
    c.write(burst)
    time.sleep(0.1)
    sim.config.time_scale = 20                          # now let the moves run out quickly
    # the ring kept 128 bytes: 12 whole lines and the fragment "X-14.5F9"; the rest is lost
    replies = [c.readline(timeout=30) for _ in range(13)]
    assert replies == ["ok"] * 13                       # plus 12 intact lines of the 20
    assert c.readline(timeout=0.3) is None
    assert sim.snapshot()["rx_dropped"] == 72
    c.write(b"X-9.5\n")                                 # completes the fragment: "X-14.5F9X-9.5"
    assert c.readline(timeout=10) == "error:25"         # repeated word, as on the firmware
    assert [r["end"][0] for r in sim.executed][-1] != -9.5


def test_feed_hold_and_resume(grbl_sim, connect):
    sim = grbl_sim(time_scale=1)
    c = connect(sim)
    assert c.command("G1 X-30 F480") == ["ok"]          # 8 mm/s, 0.8 s to stop at 10 mm/s^2
    _wait_state(c, "Run")
    time.sleep(0.8)
    c.write(b"!")
    time.sleep(0.05)   # '?' in the same pass as '!' is reported first (protocol_exec_rt_system order)
    seen = [c.status() for _ in range(3)]
    assert seen[0].startswith("<Hold:1"), seen
    held = _wait_state(c, "Hold:0", 10)
    p1 = _mpos(held)
    time.sleep(0.3)
    assert _mpos(c.status()) == p1                    # stays put while held
    assert "FS:0," in c.status()
    c.write(b"~")
    _wait_state(c, "Run", 5)
    sim.config.time_scale = 20                          # the rest of the move need not take real time
    for _ in range(2):                                  # +10 % twice (one flag per pass, as the firmware's bits)
        c.write(bytes([0x91]))
        time.sleep(0.05)
    # a report that carries WCO defers Ov to the next one (report.c), so look at two
    assert any("|Ov:120,100,100" in c.status() for _ in range(2))
    assert _wait_state(c, "Idle", 30)
    ex = sim.executed
    assert len(ex) == 1 and ex[0]["end"] == pytest.approx([-30, 0, 0]) and "partial" not in ex[0]


def test_soft_reset_while_moving_alarms_and_locks(grbl_sim, connect):
    sim = grbl_sim(time_scale=5)
    c = connect(sim)
    assert c.command("G1 X-100 F600") == ["ok"]
    c.write("G1 X-50 Y-50\n")
    c.wait_for(lambda s: s == "ok")
    _wait_state(c, "Run")
    time.sleep(0.3)
    c.write(b"\x18")
    got = c.wait_for(lambda s: s.startswith("[MSG:"))
    assert got == ["ALARM:3", "Grbl 1.1h ['$' for help]", "[MSG:'$H'|'$X' to unlock]"]
    r = c.status()
    assert r.startswith("<Alarm|")
    stop = _mpos(r)
    assert -100 < stop[0] < 0
    assert c.command("G0 X0") == ["error:9"]
    assert c.command("$X") == ["[MSG:Caution: Unlocked]", "ok"]
    assert c.command("G0 X0") == ["ok"]
    _wait_state(c, "Idle")
    ex = sim.executed
    assert ex[0]["partial"] is True and ex[0]["line"] == 1
    assert ex[0]["end"] == pytest.approx(list(stop), abs=1e-3)
    assert [r["line"] for r in ex] == [1, 5]            # the queued second move (line 2) never ran


def test_soft_limit_alarm_locks_until_reset(grbl_sim, connect):
    sim = grbl_sim(time_scale=20, settings={22: 1, 20: 1})
    c = connect(sim)
    assert c.readline() == "[MSG:'$H'|'$X' to unlock]"
    assert c.command("$X")[-1] == "ok"
    assert c.command("G0 X-10") == ["ok"]
    _wait_state(c, "Idle")
    c.write("G0 X10\n")                                # beyond the envelope [-200, 0]
    got = c.wait_for(lambda s: s.startswith("[MSG:"))
    assert got == ["ALARM:2", "[MSG:Reset to continue]"]
    c.write(b"?")
    c.write(b"$X\n")
    assert c.readline(timeout=0.5) is None              # locked: no status, no ok
    c.write(b"\x18")
    got = c.wait_for(lambda s: s.startswith("[MSG:"))
    assert got == ["Grbl 1.1h ['$' for help]", "[MSG:'$H'|'$X' to unlock]"]
    r = c.status()
    assert r.startswith("<Alarm|")
    assert _mpos(r)[0] == pytest.approx(-10, abs=1e-3)  # stopped before the limit
    # the same happens in check mode
    assert c.command("$X")[-1] == "ok"
    assert c.command("$C")[-1] == "ok"
    c.write("G0 Y5\n")
    assert c.wait_for(lambda s: s.startswith("[MSG:")) == ["ALARM:2", "[MSG:Reset to continue]"]


def test_soft_limit_while_moving_stops_in_a_controlled_way(grbl_sim, connect):
    sim = grbl_sim(time_scale=5, settings={22: 1, 20: 1})
    c = connect(sim)
    c.readline()
    assert c.command("$X")[-1] == "ok"
    assert c.command("G1 X-50 F600") == ["ok"]
    _wait_state(c, "Run")
    c.write("G1 X1\n")
    got = c.wait_for(lambda s: s.startswith("[MSG:"), timeout=20)
    assert got == ["ALARM:2", "[MSG:Reset to continue]"]
    ex = sim.executed
    assert len(ex) == 1 and ex[0]["partial"] is True and ex[0]["end"][0] > -50


def test_jog_and_jog_cancel(grbl_sim, connect):
    sim = grbl_sim(time_scale=2, settings={22: 1, 20: 1})
    c = connect(sim)
    c.readline()
    assert c.command("$X")[-1] == "ok"
    assert c.command("$J=G91 X-2 F600") == ["ok"]
    _wait_state(c, "Idle")
    assert _mpos(c.status())[0] == pytest.approx(-2, abs=1e-3)
    assert c.command("$J=G91 X10 F600") == ["error:15"]   # past the soft limit: an error, not an alarm
    assert c.command("$J=X-5") == ["error:22"]             # jog needs F
    assert c.command("$J=G91 Y-100 F300") == ["ok"]
    _wait_state(c, "Jog")
    assert c.command("G0 X-1") == ["error:9"]              # G-code locked out during a jog
    time.sleep(0.5)
    c.write(bytes([0x85]))
    r = _wait_state(c, "Idle", 10)
    y = _mpos(r)[1]
    assert -100 < y < -0.1
    assert c.command("$G")[0].startswith("[GC:G0 G54 G17 G21 G90")   # jog is non-modal
    assert c.command("G1 X-3 F300") == ["ok"]             # parser position synced to where the jog stopped
    _wait_state(c, "Idle")
    ex = sim.executed
    assert ex[-1]["start"][1] == pytest.approx(y, abs=1e-3)
    assert [r["mode"] for r in ex] == ["$J", "$J", "G1"] and ex[1]["partial"] is True


def test_program_pause_m0_waits_for_cycle_start(grbl_sim, connect):
    sim = grbl_sim(time_scale=20)
    c = connect(sim)
    c.write("G1 X-2 F600\nM0\nG1 X-4\n")
    assert c.readline() == "ok"
    _wait_state(c, "Hold:0")
    assert c.readline(timeout=0.3) is None              # M0's ok comes after the resume
    assert _mpos(c.status())[0] == pytest.approx(-2, abs=1e-3)
    c.write(b"~")
    assert c.readline() == "ok" and c.readline() == "ok"
    _wait_state(c, "Idle")
    assert [r["end"][0] for r in sim.executed] == pytest.approx([-2, -4])


def test_dwell_waits_for_the_planner_to_drain(grbl_sim, connect):
    sim = grbl_sim(time_scale=10)
    c = connect(sim)
    assert c.command("G1 X-5 F300") == ["ok"]           # ~1 s simulated (0.1 s wall)
    t0 = time.monotonic()
    assert c.command("G4 P2") == ["ok"]                 # drain, then 2 s simulated
    elapsed = time.monotonic() - t0
    assert elapsed >= 0.25
    ex = sim.executed
    assert [r["mode"] for r in ex] == ["G1", "G4"]


def test_time_scale_shortens_wall_time(grbl_sim, connect):
    def run(scale: float) -> float:
        sim = grbl_sim(time_scale=scale)
        c = connect(sim)
        assert c.command("G1 X-40 F600") == ["ok"]        # 4 s at 10 mm/s plus ramps
        t0 = time.monotonic()
        _wait_state(c, "Idle", 60)
        return time.monotonic() - t0

    slow, fast = run(4.0), run(40.0)
    assert slow >= 0.9 * 4.0 / 4.0
    assert fast < slow / 2


def test_baud_pacing_is_not_faster_than_the_wire(grbl_sim, connect, stream):
    sim = grbl_sim(time_scale=1, baud=9600)              # 960 bytes/s
    c = connect(sim)
    lines = ["(" + "x" * 18 + ")"] * 40                  # 21 bytes each with LF -> 840 bytes in, 160 out
    t0 = time.monotonic()
    assert stream(c, lines) == ["ok"] * 40
    elapsed = time.monotonic() - t0
    assert elapsed >= 0.85 * 840 / 960
    t0 = time.monotonic()
    settings = c.command("$$")                          # the other direction: ~350 bytes out
    elapsed = time.monotonic() - t0
    nbytes = sum(len(s) + 2 for s in settings)
    assert nbytes > 300 and elapsed >= 0.85 * nbytes / 960


def test_safety_door_stops_and_restores_with_delay(grbl_sim, connect):
    sim = grbl_sim(time_scale=10)
    c = connect(sim)
    assert c.command("M3 S500") == ["ok"]
    assert c.command("G1 X-50 F600") == ["ok"]
    _wait_state(c, "Run")
    c.write(bytes([0x84]))
    assert c.readline() == "[MSG:Check Door]"
    r = _wait_state(c, "Door:0", 10)                    # stopped, door (virtually) closed: ready
    c.status()
    assert "A:" not in c.status()                       # spindle off while the door is open
    c.write(b"~")
    _wait_state(c, "Door:3", 5)                        # restoring: 4 s spindle delay (simulated)
    _wait_state(c, "Run", 10)
    # moving on from where the door stopped it (the first Run report may come before the first step:
    # seen under load, X still -0.0)
    deadline = time.monotonic() + 5
    while (x := _mpos(c.status())[0]) >= _mpos(r)[0] and time.monotonic() < deadline:
        time.sleep(0.02)
    assert x < _mpos(r)[0]
    sim.config.time_scale = 50
    _wait_state(c, "Idle", 20)
    assert sim.executed[-1]["end"] == pytest.approx([-50, 0, 0]) and "partial" not in sim.executed[-1]


def test_dwell_pauses_during_a_feed_hold(grbl_sim, connect):
    sim = grbl_sim(time_scale=10)
    c = connect(sim)
    c.write(b"G4 P1\n")                                 # 0.1 s wall
    time.sleep(0.03)
    c.write(b"!")
    _wait_state(c, "Hold:0", 5)
    time.sleep(0.3)                                     # longer than the whole dwell
    assert c.readline(timeout=0.01) is None             # the dwell waits for the resume
    c.write(b"~")
    assert c.readline(timeout=5) == "ok"


def test_sleep_then_reset_gives_alarm(grbl_sim, connect):
    c = connect(grbl_sim(time_scale=10))
    c.write(b"$SLP\n")
    assert c.readline() == "ok" and c.readline() == "[MSG:Sleeping]"
    assert c.status().startswith("<Sleep|")
    c.write(b"G0 X-1\n")
    assert c.readline(timeout=0.2) is None              # nothing is processed while asleep
    c.write(b"\x18")
    assert c.wait_for(lambda s: s.startswith("[MSG:")) == ["Grbl 1.1h ['$' for help]", "[MSG:'$H'|'$X' to unlock]"]


def test_hard_limit_switch_alarm_and_pin_state(grbl_sim, connect):
    # unhomed machine standing 10 mm from the X switch: MPos X reads 0, the switch is at MPos +10
    sim = grbl_sim(time_scale=20, settings={21: 1}, power_on_position=(-10.0, -100.0, -5.0))
    c = connect(sim)
    c.write("G1 X30 F600\n")
    got = c.wait_for(lambda s: s.startswith("[MSG:"), timeout=20)
    assert got == ["ok", "ALARM:1", "[MSG:Reset to continue]"]
    c.write(b"?")
    assert c.readline(timeout=0.3) is None             # locked like a soft limit
    c.write(b"\x18")
    assert c.wait_for(lambda s: s.startswith("[MSG:")) == ["Grbl 1.1h ['$' for help]", "[MSG:'$H'|'$X' to unlock]"]
    r = c.status()
    assert r.startswith("<Alarm|") and "|Pn:X" in r     # still on the switch
    assert 10.0 <= _mpos(r)[0] < 10.2
    assert sim.executed[-1]["partial"] is True
    assert c.command("$X")[-1] == "ok"
    assert c.command("G1 X5 F600") == ["ok"]            # moving off the switch is allowed
    _wait_state(c, "Idle")
    assert "Pn:" not in c.status()


def test_5000_line_program_executes_exactly_once_in_order(grbl_sim, connect, stream):
    fast = {110: 20000.0, 111: 20000.0, 112: 20000.0, 120: 3000.0, 121: 3000.0, 122: 3000.0}
    sim = grbl_sim(time_scale=50, settings=fast)
    c = connect(sim)
    offset = (-190.0, -190.0, -10.0)
    head = ["G21G90G94", "G10L2P1X-190Y-190Z-10", "G0Z1", "G0X0Y0", "G1Z-1F6000"]
    points = []
    for i in range(5000 - len(head)):
        row, col = divmod(i, 60)
        x = (col if row % 2 == 0 else 59 - col) * 0.5
        points.append((x, row * 0.5 + (i % 3) * 0.01))
    lines = head + [f"G1X{x:.3f}Y{y:.3f}" for x, y in points]
    assert stream(c, lines, timeout=120) == ["ok"] * len(lines)
    _wait_state(c, "Idle", 60)
    ex = sim.executed
    # ground truth by arithmetic: machine = work + G54 offset; lines 3..5 are the lead-in
    assert [r["line"] for r in ex] == list(range(3, len(lines) + 1))
    for rec, (x, y) in zip(ex[3:], points):
        assert rec["end"] == pytest.approx([x + offset[0], y + offset[1], -1 + offset[2]], abs=1e-6)
        assert rec["mode"] == "G1" and "partial" not in rec
    for a, b in zip(ex, ex[1:]):
        assert a["end"] == b["start"]
    assert sim.snapshot()["rx_dropped"] == 0
