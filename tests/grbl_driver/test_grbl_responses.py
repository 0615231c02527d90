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


#: Grbl 1.1h's override bytes as its documentation gives them (doc/markdown/commands.md, "Real-time
#: commands"; /work/shared/reference/grbl-protocol.md): feed 0x90 100 %, 0x91/0x92 +/-10 %, 0x93/0x94
#: +/-1 %; rapid 0x95/0x96/0x97 100/50/25 %; spindle 0x99 100 %, 0x9A/0x9B +/-10 %, 0x9C/0x9D +/-1 %.
#: Feed and spindle are clamped to 10..200 % (config.h MIN/MAX_*_OVERRIDE).
GRBL_STEPS = {"feed": {0x90: None, 0x91: 10, 0x92: -10, 0x93: 1, 0x94: -1},
              "spindle": {0x99: None, 0x9A: 10, 0x9B: -10, 0x9C: 1, 0x9D: -1}}
GRBL_RAPID = {0x95: 100, 0x96: 50, 0x97: 25}


def _grbl_applies(kind: str, value: int, byte: int) -> int:
    """What Grbl does with one override byte; a byte it does not know for that override fails the test."""
    if kind == "rapid":
        return GRBL_RAPID[byte]
    step = GRBL_STEPS[kind][byte]
    return 100 if step is None else max(10, min(200, value + step))


def _apply(kind: str, start: int, data: bytes) -> int:
    """The override after Grbl has taken every byte of ``data``."""
    v = start
    for b in data:
        v = _grbl_applies(kind, v, b)
    return v


@pytest.mark.parametrize("kind", ["feed", "spindle"])
@pytest.mark.parametrize("start,target", [(100, 150), (100, 37), (180, 100), (10, 200), (63, 71), (120, 118)])
def test_override_bytes_reach_target(kind: str, start: int, target: int) -> None:
    data = override_bytes(kind, start, target)
    assert _apply(kind, start, data) == target
    assert len(data) <= 1 + 10 + 9


@pytest.mark.parametrize("name,byte", [
    ("STATUS", b"?"), ("HOLD", b"!"), ("RESUME", b"~"), ("RESET", b"\x18"), ("DOOR", b"\x84"),
    ("JOG_CANCEL", b"\x85"), ("FEED_100", b"\x90"), ("FEED_PLUS_10", b"\x91"), ("FEED_MINUS_10", b"\x92"),
    ("FEED_PLUS_1", b"\x93"), ("FEED_MINUS_1", b"\x94"), ("RAPID_100", b"\x95"), ("RAPID_50", b"\x96"),
    ("RAPID_25", b"\x97"), ("SPINDLE_100", b"\x99"), ("SPINDLE_PLUS_10", b"\x9a"),
    ("SPINDLE_MINUS_10", b"\x9b"), ("SPINDLE_PLUS_1", b"\x9c"), ("SPINDLE_MINUS_1", b"\x9d"),
])
def test_realtime_bytes_are_grbls_documented_ones(name: str, byte: bytes) -> None:
    assert getattr(RT, name) == byte


def test_rapid_override_and_bad_values() -> None:
    assert [override_bytes("rapid", 100, p) for p in (25, 50, 100)] == [b"\x97", b"\x96", b"\x95"]
    with pytest.raises(ValueError):
        override_bytes("rapid", 100, 30)
    with pytest.raises(ValueError):
        override_bytes("feed", 100, 250)
