"""MachineController + GrblMachine against the scripted controller (protocol-level behaviour)."""

from __future__ import annotations

import pytest

from cellctl.errors import DeviceError
from cellctl.machine import (JOB_ALARM, JOB_ERROR, JOB_FINISHED, JOB_LINK_LOST, Job, MachineController)
from cellctl.machine.grbl import GrblMachine
from drivers.grbl.program import clean_program

TIMEOUT = 20.0


def make(link, **kw) -> MachineController:
    m = GrblMachine("handler://", link_factory=lambda: link, banner_wait=0.05, lost_ok_s=0.5, **kw)
    c = MachineController(m)
    c.open()
    return c


def job(texts: list[str], **kw) -> Job:
    return Job(lines=clean_program(texts), total=len(texts), **kw)


def test_streams_all_lines_in_order(scripted) -> None:
    grbl, transport, link = scripted
    prog = [f"G1X{i}Y{i % 7}F1000" for i in range(300)]
    c = make(link)
    try:
        c.start(job(prog)).result(5)
        snap = c.wait(lambda s: s.job == JOB_FINISHED, TIMEOUT)
        assert grbl.lines == prog
        assert snap.lines_acked == 300 and snap.progress == 1.0 and snap.line == 300 and not snap.errors
        assert snap.bytes_sent == sum(len(p) + 1 for p in prog)
    finally:
        c.close()


def test_first_error_holds_then_resets_and_reports_in_words(scripted) -> None:
    grbl, transport, link = scripted
    grbl.hook = lambda line: b"error:33\r\n" if line == "G2X5Y5R0" else None
    prog = ["G21", "G1X1F100", "G2X5Y5R0"] + [f"G1X{i}" for i in range(200)]
    c = make(link)
    try:
        c.start(job(prog)).result(5)
        snap = c.wait(lambda s: s.job == JOB_ERROR, TIMEOUT)
        assert snap.errors[0].line == 3 and snap.errors[0].code == 33
        # in words, as Grbl 1.1h documents error 33 (doc/markdown/interface.md): "Motion command has an
        # invalid target. G2, G3, and G38.2 generates this error, if the arc is impossible to generate ..."
        text = snap.errors[0].text.lower()
        assert "has an invalid target" in text and "the arc is impossible to generate" in text, text
        assert b"!" in grbl.realtime and b"\x18" in grbl.realtime
        assert grbl.realtime.index(b"!") < grbl.realtime.index(b"\x18")   # hold first, then flush
        assert len(grbl.lines) < len(prog)
    finally:
        c.close()


def test_alarm_halts_job_and_nothing_more_is_sent(scripted) -> None:
    grbl, transport, link = scripted

    def hook(line: str) -> bytes | None:
        if line == "G1X50":
            grbl.state = "Alarm"
            return b"ALARM:2\r\n[MSG:Reset to continue]\r\n"
        return None
    grbl.hook = hook
    grbl.hold_acks = False
    prog = ["G1X1F100", "G1X50"] + [f"G1X{i}" for i in range(2, 400)]
    c = make(link)
    try:
        c.start(job(prog)).result(5)
        snap = c.wait(lambda s: s.job == JOB_ALARM, TIMEOUT)
        assert snap.last_alarm is not None and snap.last_alarm.code == 2
        assert "travel" in snap.last_alarm.text.lower()
        n = len(grbl.lines)
        c.wait(lambda s: True, 0.1)
        import time
        time.sleep(0.5)
        assert len(grbl.lines) == n
        with pytest.raises(DeviceError):
            c.start(job(["G0X0"])).result(5)      # locked: refuse to start in Alarm
    finally:
        c.close()


def test_link_lost_halts_and_requires_rearm(scripted) -> None:
    grbl, transport, link = scripted
    grbl.hold_acks = True          # controller swallows responses: the stream blocks
    c = make(link)
    try:
        c.start(job([f"G1X{i}F100" for i in range(100)])).result(5)
        c.wait(lambda s: s.lines_sent > 0, TIMEOUT)
        transport.lose()
        snap = c.wait(lambda s: s.job == JOB_LINK_LOST, TIMEOUT)
        assert snap.link == "link lost" and "link lost" in snap.message
        with pytest.raises(Exception):
            c.hold().result(5)
    finally:
        c.close()


def test_no_status_reply_is_link_lost(scripted) -> None:
    grbl, transport, link = scripted
    c = make(link, status_timeout=0.6)
    try:
        grbl.status = lambda: b""    # controller stops answering '?'
        snap = c.wait(lambda s: s.link == "link lost", TIMEOUT)
        assert "no status reply" in snap.message
    finally:
        c.close()


def test_lost_ok_is_detected_and_job_completes(scripted) -> None:
    grbl, transport, link = scripted
    grbl.hook = lambda line: b"" if line == "G1X7" else None   # swallow one ok
    prog = [f"G1X{i}F100" if i == 0 else f"G1X{i}" for i in range(20)]
    c = make(link)
    try:
        c.start(job(prog)).result(5)
        snap = c.wait(lambda s: s.job == JOB_FINISHED, TIMEOUT)
        assert snap.lines_acked == 20 and "ok(s) lost" in snap.message
        assert grbl.lines == prog
    finally:
        c.close()


def test_jog_override_unlock_home_bytes(scripted) -> None:
    grbl, transport, link = scripted
    c = make(link)
    try:
        c.jog(1.5, 0, -2, 300).result(5)
        c.override("feed", 120).result(5)
        c.override("rapid", 50).result(5)
        c.jog_cancel().result(5)
        c.unlock().result(5)
        c.home().result(5)
        c.wait(lambda s: "$H" in grbl.lines and b"\x96" in grbl.realtime, TIMEOUT)
        assert grbl.lines[:3] == ["$J=G91G21X1.500Z-2.000F300", "$X", "$H"]
        assert b"\x85" in grbl.realtime
        # override steps go one at a time (Grbl merges identical requests): +10, +10, then rapid 50 %
        assert [b for b in grbl.realtime if b != b"\x85"][:3] == [b"\x91", b"\x91", b"\x96"]
    finally:
        c.close()


def test_rearm_reconnects_after_link_lost_and_a_new_job_runs() -> None:
    from drivers.grbl.link import GrblLink
    from drivers.grbl.transport import HandlerTransport

    from .conftest import ScriptedGrbl
    first, second = ScriptedGrbl(), ScriptedGrbl()
    t1 = HandlerTransport(first)
    links = [GrblLink(t1), GrblLink(HandlerTransport(second))]
    m = GrblMachine("handler://", link_factory=lambda: links.pop(0), banner_wait=0.05)
    c = MachineController(m)
    c.open()
    try:
        t1.lose()
        c.wait(lambda s: s.link == "link lost", TIMEOUT)
        with pytest.raises(Exception):
            c.start(job(["G0X1"])).result(5)      # nothing is sent before the operator re-arms
        c.rearm().result(10)
        assert c.wait(lambda s: s.link == "connected", TIMEOUT).message == "link re-armed"
        c.start(job(["G0X1", "G0X2"])).result(5)
        c.wait(lambda s: s.job == JOB_FINISHED, TIMEOUT)
        assert second.lines == ["G0X1", "G0X2"] and first.lines == []
    finally:
        c.close()


def test_a_long_dwell_is_not_mistaken_for_a_lost_ok(scripted) -> None:
    import threading
    grbl, transport, link = scripted

    def release() -> None:
        grbl.hold_acks = False
        transport.push(grbl.release())

    def hook(line: str) -> bytes | None:
        if line == "N5G4P2":        # Grbl answers a dwell only after it (Idle meanwhile); lines behind it wait
            grbl.hold_acks = True
            threading.Timer(2.0, release).start()
        return None
    grbl.hook = hook
    c = make(link)                  # lost_ok_s = 0.5 s
    try:
        c.start(job(["G1X1F100", "N5G4P2", "G1X2"])).result(5)
        snap = c.wait(lambda s: s.job == JOB_FINISHED, TIMEOUT)
        assert "lost" not in snap.message and snap.lines_acked == 3
        assert not any("ok lost" in e for e in c.backend.events)
    finally:
        c.close()
