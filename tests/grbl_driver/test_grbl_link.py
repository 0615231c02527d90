"""The link over an injected transport: framing, send-response helpers, real-time bytes, loss."""

from __future__ import annotations

import time

import pytest

from cellctl.errors import GcodeError, LinkLost
from drivers.grbl.responses import RT, Kind


def test_helpers_read_settings_info_offsets(scripted) -> None:
    grbl, transport, link = scripted
    assert link.settings() == {110: 500.0, 130: 200.0}
    assert link.build_info() == ("1.1h.20190830:", "V,15,128")
    offs = link.offsets()
    assert offs["G54"] == (-200.0, -200.0, -10.0) and "TLO" not in offs
    st = link.query_status()
    assert st.state == "Idle" and st.mpos == (0.0, 0.0, 0.0)
    assert link.soft_reset() == "1.1h"


def test_error_in_send_response_raises(scripted) -> None:
    grbl, transport, link = scripted
    grbl.replies["G5"] = b"error:20\r\n"
    with pytest.raises(GcodeError) as info:
        link.command("G5")
    assert info.value.code == 20


def test_realtime_bytes_are_not_framed_and_count_as_sent(scripted) -> None:
    grbl, transport, link = scripted
    link.send_line("G1X1F100")
    link.send_realtime(RT.HOLD)
    assert bytes(transport.written) == b"G1X1F100\n!"
    assert link.bytes_sent == 10
    assert link.wait_for({Kind.OK}, 1.0) is not None


def test_split_and_crlf_framing(scripted) -> None:
    grbl, transport, link = scripted
    transport.push(b"o")
    transport.push(b"k\r")
    transport.push(b"\nALARM:")
    transport.push(b"2\r\n")
    kinds = []
    deadline = time.monotonic() + 2
    while len(kinds) < 2 and time.monotonic() < deadline:
        r = link.get(0.1)
        if r:
            kinds.append((r.kind, r.code))
    assert kinds == [(Kind.OK, None), (Kind.ALARM, 2)]


def test_lost_link_raises_linklost_on_read_and_write(scripted) -> None:
    grbl, transport, link = scripted
    transport.lose()
    with pytest.raises(LinkLost):
        deadline = time.monotonic() + 2
        while time.monotonic() < deadline:
            link.get(0.05)
    with pytest.raises(LinkLost):
        link.send_line("G0X0")


def test_status_query_is_repeated_while_the_board_boots(scripted) -> None:
    grbl, transport, link = scripted
    real = grbl.status
    calls = {"n": 0}

    def booting() -> bytes:            # an Arduino resetting on port open: the first '?' is lost
        calls["n"] += 1
        return b"" if calls["n"] == 1 else real()
    grbl.status = booting
    st = link.query_status(timeout=3.0, every=0.2)
    assert st.state == "Idle" and calls["n"] == 2
    assert b"\x18" not in grbl.realtime                 # no reset was needed
