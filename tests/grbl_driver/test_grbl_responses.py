"""Response classification and override byte sequences (no port)."""

from __future__ import annotations

import pytest

from drivers.grbl.responses import RT, Kind, override_bytes, parse_response


@pytest.mark.parametrize("line,kind,code,text,name", [
    ("ok", Kind.OK, None, "", ""),
    ("error:22", Kind.ERROR, 22, "22", ""),
    ("ALARM:3", Kind.ALARM, 3, "3", ""),
    ("<Idle|MPos:0.000,0.000,0.000|FS:0,0>", Kind.STATUS, None, "Idle|MPos:0.000,0.000,0.000|FS:0,0", ""),
    ("Grbl 1.1h ['$' for help]", Kind.BANNER, None, "1.1h", ""),
    ("[MSG:'$H'|'$X' to unlock]", Kind.MSG, None, "'$H'|'$X' to unlock", ""),
    ("[GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]", Kind.GC, None, "G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0", ""),
    ("[VER:1.1h.20190830:]", Kind.VER, None, "1.1h.20190830:", ""),
    ("[OPT:V,15,128]", Kind.OPT, None, "V,15,128", ""),
    ("[G54:-10.000,0.000,0.000]", Kind.PARAM, None, "-10.000,0.000,0.000", "G54"),
    ("[PRB:0.000,0.000,0.000:0]", Kind.PARAM, None, "0.000,0.000,0.000:0", "PRB"),
    ("[HLP:$$ $# $G]", Kind.HELP, None, "$$ $# $G", ""),
    ("$110=500.000", Kind.SETTING, None, "500.000", "$110"),
    ("$N0=G54", Kind.SETTING, None, "G54", "$N0"),
    (">G54G20:ok", Kind.STARTUP, None, "G54G20", ""),
    (">G54G20:error:7", Kind.STARTUP, 7, "G54G20", ""),
    ("garbage", Kind.OTHER, None, "garbage", ""),
])
def test_parse_response(line: str, kind: Kind, code: int | None, text: str, name: str) -> None:
    r = parse_response(line)
    assert (r.kind, r.code, r.text, r.name) == (kind, code, text, name)
    assert r.is_ack == (kind in (Kind.OK, Kind.ERROR))


def _apply(kind: str, start: int, data: bytes) -> int:
    """What Grbl does with the override bytes (realtime_cmds.md), to check the sequences."""
    v = start
    if kind == "feed":
        steps = {RT.FEED_100[0]: None, RT.FEED_PLUS_10[0]: 10, RT.FEED_MINUS_10[0]: -10,
                 RT.FEED_PLUS_1[0]: 1, RT.FEED_MINUS_1[0]: -1}
    else:
        steps = {RT.SPINDLE_100[0]: None, RT.SPINDLE_PLUS_10[0]: 10, RT.SPINDLE_MINUS_10[0]: -10,
                 RT.SPINDLE_PLUS_1[0]: 1, RT.SPINDLE_MINUS_1[0]: -1}
    for b in data:
        s = steps[b]
        v = 100 if s is None else max(10, min(200, v + s))
    return v


@pytest.mark.parametrize("kind", ["feed", "spindle"])
@pytest.mark.parametrize("start,target", [(100, 150), (100, 37), (180, 100), (10, 200), (63, 71), (120, 118)])
def test_override_bytes_reach_target(kind: str, start: int, target: int) -> None:
    data = override_bytes(kind, start, target)
    assert _apply(kind, start, data) == target
    assert len(data) <= 1 + 10 + 9


def test_rapid_override_and_bad_values() -> None:
    assert override_bytes("rapid", 100, 25) == RT.RAPID_25
    with pytest.raises(ValueError):
        override_bytes("rapid", 100, 30)
    with pytest.raises(ValueError):
        override_bytes("feed", 100, 250)
