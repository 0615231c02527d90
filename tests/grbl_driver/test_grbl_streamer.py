"""The pure streaming core: character counting, send-response lines, stop at first error."""

from __future__ import annotations

import pytest

from cellctl.errors import GcodeError
from cellctl.machine.streamer import Streamer
from drivers.grbl.program import ProgramLine, clean_program


def lines(texts: list[str]) -> list[ProgramLine]:
    return list(clean_program(texts))


def pump(s: Streamer) -> list[ProgramLine]:
    out = []
    while (ln := s.next_line()) is not None:
        s.mark_sent(ln)
        out.append(ln)
    return out


def test_character_counting_fills_but_never_overfills() -> None:
    prog = lines([f"G1X{i}.000Y0F1000" for i in range(20)])   # 15..16 bytes each
    s = Streamer(prog, rx_size=128)
    first = pump(s)
    assert sum(p.size for p in first) <= 128 < sum(p.size for p in first) + prog[len(first)].size
    ack = s.on_response(True)
    assert ack.line is first[0]
    more = pump(s)
    assert more and s.window.used <= 128


def test_sync_lines_wait_for_an_empty_window_and_block_until_acked() -> None:
    s = Streamer(lines(["G1X1F100", "G1X2", "$110=600", "G1X3", "G10L20P1X0"]), rx_size=128)
    assert [p.text for p in pump(s)] == ["G1X1F100", "G1X2"]       # $110 waits for empty buffer
    s.on_response(True)
    assert pump(s) == []
    s.on_response(True)
    assert [p.text for p in pump(s)] == ["$110=600"]               # alone
    assert pump(s) == []
    s.on_response(True)
    assert [p.text for p in pump(s)] == ["G1X3"]
    s.on_response(True)
    assert [p.text for p in pump(s)] == ["G10L20P1X0"]
    s.on_response(True)
    assert s.done and s.acked == 5


def test_first_error_halts_sending_and_is_recorded_with_its_source_line() -> None:
    s = Streamer(lines(["G21", "(c)", "G1X1F100", "G1X2", "G1X3"] + ["G1X4"] * 30), rx_size=40)
    pump(s)
    s.on_response(True)
    ack = s.on_response(False, 33)
    assert ack.line.source == 3 and not ack.ok
    assert s.halted == "error:33 on line 3"
    assert s.next_line() is None
    assert s.errors[0].code == 33


def test_check_mode_continues_past_errors() -> None:
    s = Streamer(lines(["G1X1", "G1X2F100", "G5"]), rx_size=128, stop_on_error=False)
    pump(s)
    s.on_response(False, 22)
    s.on_response(True)
    s.on_response(False, 20)
    assert s.done and [(e.line.source, e.code) for e in s.errors] == [(1, 22), (3, 20)]


def test_line_that_cannot_fit_an_empty_buffer_is_an_error() -> None:
    s = Streamer([ProgramLine("G1X" + "1" * 60, 1)], rx_size=32)
    with pytest.raises(GcodeError):
        s.next_line()


def test_lost_ack_recovery_and_reset_flush() -> None:
    s = Streamer(lines(["G1X1F100", "G1X2", "G1X3"]), rx_size=128)
    pump(s)
    s.on_response(True)
    lost = s.recover_lost_ack()
    assert lost is not None and lost.lost and lost.line.source == 2
    dropped = s.flush_after_reset()
    assert [p.source for p in dropped] == [3] and s.window.is_empty()
    with pytest.raises(LookupError):
        s.on_response(True)


def test_send_response_mode_keeps_one_line_in_flight() -> None:
    s = Streamer(lines(["G1X1F100", "G1X2", "G1X3"]), rx_size=128, send_response=True)
    assert [p.text for p in pump(s)] == ["G1X1F100"]
    s.on_response(True)
    assert [p.text for p in pump(s)] == ["G1X2"]
