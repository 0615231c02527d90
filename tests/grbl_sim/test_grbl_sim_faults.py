"""Each injected fault behaves as specified (real pty, pyserial client)."""

from __future__ import annotations

import time

import pytest
import serial

from simulators.grbl import Faults

PROGRAM = [f"G1 X{-(i + 1):d} F3000" for i in range(10)]    # line k ends at X = -k


def _send_each(c, lines):
    return [c.command(line)[-1] for line in lines]


def _idle(c, timeout=20.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if c.status().startswith("<Idle"):
            return
        time.sleep(0.01)
    raise AssertionError("not idle")


def test_error_at_line_is_answered_and_not_executed(grbl_sim, connect):
    sim = grbl_sim(time_scale=50, faults=Faults(error_at_line=(4, 33)))
    c = connect(sim)
    assert _send_each(c, PROGRAM) == ["ok"] * 3 + ["error:33"] + ["ok"] * 6
    _idle(c)
    assert [r["line"] for r in sim.executed] == [1, 2, 3, 5, 6, 7, 8, 9, 10]
    assert sim.faults.fired == ["error_at_line:4"]


def test_swallowed_ok_line_still_executes(grbl_sim, connect):
    sim = grbl_sim(time_scale=50, faults=Faults(swallow_ok_at_line=3))
    c = connect(sim)
    for line in PROGRAM:
        c.write(line + "\n")
        time.sleep(0.01)
    replies: list[str] = []
    deadline = time.monotonic() + 10
    while len(replies) < 9 and time.monotonic() < deadline:
        r = c.readline(timeout=0.5)
        if r is not None:
            replies.append(r)
    assert replies == ["ok"] * 9
    assert c.readline(timeout=0.3) is None               # the tenth ok never comes
    _idle(c)
    assert [r["line"] for r in sim.executed] == list(range(1, 11))


def test_soft_reset_at_line(grbl_sim, connect):
    sim = grbl_sim(time_scale=5, faults=Faults(reset_at_line=3))
    c = connect(sim)
    assert c.command("G1 X-20 F600") == ["ok"]
    assert c.command("G1 Y-20") == ["ok"]
    c.write("G1 Z-5\n")                                  # line 3: arrives as a reset instead
    got = c.wait_for(lambda s: s.startswith("[MSG:"))
    assert got == ["ALARM:3", "Grbl 1.1h ['$' for help]", "[MSG:'$H'|'$X' to unlock]"]
    ex = sim.executed
    assert ex[-1]["partial"] is True and all(r["line"] != 3 for r in ex)


def test_close_after_lines_drops_the_port(grbl_sim, connect):
    sim = grbl_sim(time_scale=50, faults=Faults(close_after_lines=2))
    c = connect(sim)
    assert c.command("G1 X-1 F600") == ["ok"]
    assert c.command("G1 X-2") == ["ok"]
    with pytest.raises((serial.SerialException, OSError)):
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            c.write(b"?")
            c.port.read(100)
            time.sleep(0.02)
    assert sim.wait(lambda s: s["link_closed"], timeout=5)
    with pytest.raises(serial.SerialException):
        serial.Serial(sim.path, 115200, timeout=0.1)
    assert sim.wait(lambda s: s["state"] == "Idle", timeout=10)   # the machine finished what it had
    assert [r["end"][0] for r in sim.executed] == [-1, -2]


def test_drop_byte_corrupts_one_line(grbl_sim, connect):
    sim = grbl_sim(time_scale=50)
    c = connect(sim)
    assert sim.wait(lambda s: s["bytes_received"] == 1)   # the client's reset byte came first
    base = 1
    sim.faults.drop_byte_at = base + len("G1 X-1 F600\n") + 4     # the '-' of "G1 X-2"
    assert c.command("G1 X-1 F600") == ["ok"]
    assert c.command("G1 X-2") == ["ok"]                # became "G1 X2": still valid G-code
    assert c.command("G1 X-3") == ["ok"]
    _idle(c)
    assert [r["end"][0] for r in sim.executed] == [-1, 2, -3]
    assert sim.faults.fired == [f"drop_byte_at:{base + 16}"]


def test_garbled_newline_merges_two_lines(grbl_sim, connect):
    sim = grbl_sim(time_scale=50)
    c = connect(sim)
    assert sim.wait(lambda s: s["bytes_received"] == 1)
    base = 1
    sim.faults.garble_byte_at = base + len("G1 X-1 F600")        # '\n' (0x0A) -> 0x0B: whitespace
    c.write(b"G1 X-1 F600\nG1 X-2\n")
    assert c.readline() == "error:24"                   # "G1X-1F600G1X-2": two motion commands
    assert c.readline(timeout=0.3) is None
    assert sim.executed == []


def test_stall_freezes_the_link_while_motion_goes_on(grbl_sim, connect):
    sim = grbl_sim(time_scale=5, faults=Faults(stall=(2, 1.0)))
    c = connect(sim)
    assert c.command("G1 X-50 F600") == ["ok"]
    c.write("G1 Y-1\n")                                  # line 2 starts the stall
    time.sleep(0.05)
    t0 = time.monotonic()
    c.write(b"?")
    first = c.readline(timeout=3)
    waited = time.monotonic() - t0
    assert waited >= 0.7                               # no status reply during the stall
    replies = [first] + [c.readline(timeout=3)]
    assert "ok" in replies
    assert sim.faults.fired == ["stall:2"]
    r = c.status()
    x = float(r.split("MPos:")[1].split(",")[0])
    assert x < -5                                      # motion went on during the stall


def test_eeprom_writes_lose_bytes_unless_send_response(grbl_sim, connect):
    sim = grbl_sim(time_scale=1, eeprom_byte_time=0.0034)   # ATmega328p: ~44 ms for a G10 L2
    c = connect(sim)
    # send-response: nothing is lost, the ok simply comes after the write
    t0 = time.monotonic()
    assert c.command("G10 L2 P1 X-10") == ["ok"]
    assert time.monotonic() - t0 >= 0.04
    assert c.command("$110=600") == ["ok"]
    assert sim.snapshot()["eeprom_lost"] == 0
    # streaming behind an EEPROM write: the bytes that arrive meanwhile are lost
    c.write(b"G10 L2 P2 X-20\n")
    time.sleep(0.01)                                    # the next lines follow without waiting for ok
    c.write(b"G0 X-1\nG0 X-2\nG0 X-3\n")
    replies = []
    while (r := c.readline(timeout=0.5)) is not None:
        replies.append(r)
    assert replies[0] == "ok" and len(replies) < 4
    assert sim.snapshot()["eeprom_lost"] > 0
