"""Status-report parsing into dataclasses and WCO/Ov memory (interface.md fields)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from cellctl.errors import DeviceError
from drivers.grbl.status import StatusTracker, parse_status


def test_full_report() -> None:
    r = parse_status("<Hold:1|MPos:-10.500,2.000,-1.250|Bf:12,100|Ln:99|FS:400,1000|Pn:XP|WCO:-5.000,0.000,1.000"
                     "|Ov:120,50,90|A:SF>")
    assert (r.state, r.substate, r.full_state) == ("Hold", 1, "Hold:1")
    assert r.mpos == (-10.5, 2.0, -1.25) and r.wpos is None
    assert (r.planner_free, r.rx_free, r.line) == (12, 100, 99)
    assert (r.feed, r.spindle, r.pins) == (400.0, 1000.0, "XP")
    assert r.wco == (-5.0, 0.0, 1.0) and r.overrides == (120, 50, 90) and r.accessories == "SF"


def test_minimal_and_f_only() -> None:
    r = parse_status("<Idle|WPos:1.000,2.000,3.000|F:0>")
    assert r.state == "Idle" and r.wpos == (1.0, 2.0, 3.0) and r.feed == 0.0 and r.spindle is None
    assert parse_status("Door:2|MPos:0,0,0").full_state == "Door:2"


@pytest.mark.parametrize("bad", ["<Dancing|MPos:0,0,0>", "<Idle|MPos:1,2>", "<Idle|FS:1>", "<Idle>",
                                 "<Idle|MPos:a,b,c>", "<Idle|MPos:0,0,0|Bf:1>", "<Hold:x|MPos:0,0,0>"])
def test_malformed_reports_raise(bad: str) -> None:
    with pytest.raises(DeviceError):
        parse_status(bad)


def test_tracker_remembers_wco_and_overrides() -> None:
    t = StatusTracker()
    a = t.update(parse_status("<Run|MPos:-10.000,-20.000,-5.000|FS:500,0|WCO:-100.000,-200.000,-10.000>"))
    assert a.wpos == pytest.approx((90.0, 180.0, 5.0))
    b = t.update(parse_status("<Run|MPos:-11.000,-20.000,-5.000|FS:500,0|Ov:110,100,100|A:S>"))
    assert b.wco == (-100.0, -200.0, -10.0) and b.wpos == pytest.approx((89.0, 180.0, 5.0))
    assert b.overrides == (110, 100, 100) and b.accessories == "S"
    c = t.update(parse_status("<Run|WPos:1.000,2.000,3.000|FS:500,0>"))
    assert c.mpos == pytest.approx((-99.0, -198.0, -7.0)) and c.accessories == "S"
    d = t.update(parse_status("<Idle|MPos:0,0,0|FS:0,0|Ov:110,100,100>"))   # Ov without A: all off
    assert d.accessories == ""


coord = st.floats(-1000, 1000, allow_nan=False).map(lambda v: round(v, 3))


@given(st.sampled_from(["Idle", "Run", "Jog", "Alarm", "Check", "Home", "Sleep"]),
       st.tuples(coord, coord, coord), st.integers(0, 15), st.integers(0, 128), st.integers(0, 100000))
def test_roundtrip_formatted_reports(state: str, pos: tuple[float, float, float], blocks: int, rx: int,
                                     feed: int) -> None:
    text = f"<{state}|MPos:{pos[0]:.3f},{pos[1]:.3f},{pos[2]:.3f}|Bf:{blocks},{rx}|FS:{feed},0>"
    r = parse_status(text)
    assert r.state == state and r.mpos == pytest.approx(pos, abs=1e-9)
    assert (r.planner_free, r.rx_free, r.feed) == (blocks, rx, float(feed))
