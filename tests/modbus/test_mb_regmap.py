"""Register-map profile: loading, validation and block/status encoding (pure)."""

from __future__ import annotations

import tomllib
from importlib import resources

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cellctl.errors import ConfigError
from cellctl.modbus_profiles import (
    ControllerStatus, Field, MotionBlock, decode_block, decode_status, decode_value, encode_block,
    encode_status, encode_value, load_regmap, quantize, regmap_from_dict,
)

RMAP = load_regmap()
DEFAULT = tomllib.loads(resources.files("cellctl.profiles").joinpath("modbus_default.toml").read_text())

coord = st.floats(min_value=-2000.0, max_value=2000.0, allow_nan=False)
blocks = st.builds(
    MotionBlock, kind=st.sampled_from(["rapid", "line", "arc_cw", "arc_ccw", "dwell", "output"]),
    x=coord, y=coord, z=coord, feed=st.floats(min_value=0, max_value=100000), spindle=st.integers(0, 65535),
    aux=st.integers(0, 65535), line=st.integers(0, 2**32 - 1), cx=coord, cy=coord,
    dwell=st.floats(min_value=0, max_value=65.0),
)


def test_default_map_layout() -> None:
    assert RMAP.slots == 32 and RMAP.stride == 21 and RMAP.blocks_per_write == 5
    assert RMAP.status_span() == (10, 20)
    assert RMAP.slot_address(1) == 100 and RMAP.slot_address(33) == 100 and RMAP.slot_address(2) == 121
    assert RMAP.has_arcs


@given(blocks, st.integers(1, 2**32 - 1))
@settings(max_examples=300, deadline=None)
def test_block_round_trip_within_scale(block: MotionBlock, seq: int) -> None:
    regs = encode_block(block, seq, RMAP)
    assert len(regs) == RMAP.stride and all(0 <= r <= 0xFFFF for r in regs)
    got_seq, got = decode_block(regs, RMAP)
    assert got_seq == seq and got.kind == block.kind and got.line == block.line and got.aux == block.aux
    for name in ("x", "y", "z", "cx", "cy"):
        assert abs(getattr(got, name) - getattr(block, name)) <= 0.0005 + 1e-9
    assert abs(got.feed - block.feed) <= 0.05 + 1e-9
    assert abs(got.dwell - block.dwell) <= 0.0005 + 1e-9
    assert quantize(got, RMAP) == got   # quantised values are fixed points


@given(st.sampled_from(["u16", "i16", "u32", "i32", "f32"]), st.sampled_from(["big", "little"]),
       st.integers(-40000, 70000))
def test_value_round_trip_or_range_error(typ: str, order: str, raw: int) -> None:
    fld = Field(0, typ, 1.0)
    bits = 16 * fld.width
    fits = typ == "f32" or (0 <= raw < 2 ** bits if typ[0] == "u" else -(2 ** (bits - 1)) <= raw < 2 ** (bits - 1))
    if not fits:
        with pytest.raises(ConfigError, match="does not fit"):
            encode_value(raw, fld, order)
        return
    assert decode_value(encode_value(raw, fld, order), fld, order) == pytest.approx(raw)


def test_word_order_is_explicit() -> None:
    fld = Field(0, "i32", 0.001)
    assert encode_value(-1.0, fld, "big") == [0xFFFF, 0xFC18]
    assert encode_value(-1.0, fld, "little") == [0xFC18, 0xFFFF]
    assert encode_value(70.0, Field(0, "u32"), "big") == [0, 70]


def test_status_round_trip() -> None:
    st_ = ControllerStatus(state="held", executed=70000, accepted=70010, free=22, alarm=2, write_index=5,
                           position=(-12.345, -0.001, -100.0), line=4242, heartbeat=65535, spindle=12000,
                           aux=3, capacity=32)
    lo, n = RMAP.status_span()
    regs = [0] * n
    for addr, words in encode_status(st_, RMAP).items():
        regs[addr - lo:addr - lo + len(words)] = words
    assert decode_status(regs, RMAP) == st_


def _with(section: str, key: str, value: object) -> dict:
    data = {k: dict(v) for k, v in DEFAULT.items()}
    data[section][key] = value
    return data


@pytest.mark.parametrize("section,key,value,match", [
    ("block", "x", {"offset": 5, "type": "i32"}, "overlaps"),
    ("block", "line", {"offset": 20, "type": "u32"}, "past the slot stride"),
    ("block", "x", {"offset": 4, "type": "i64"}, "type must be one of"),
    ("status", "state", {"address": 150}, "inside the ring"),
    ("device", "word_order", "middle", "word_order"),
    ("kinds", "spline", 9, "unknown name"),
    ("ring", "stride", 200, "exceeds one write"),
    ("block", "x", {"offset": 4, "type": "i32", "scale": 0}, "scale must be a positive"),
])
def test_bad_profiles_name_the_key(section: str, key: str, value: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        regmap_from_dict(_with(section, key, value), "bad.toml")


def test_missing_required_field_and_unreadable_file(tmp_path) -> None:
    data = {k: dict(v) for k, v in DEFAULT.items()}
    del data["status"]["executed"]
    with pytest.raises(ConfigError, match=r"bad.toml: \[status\] missing \['executed'\]"):
        regmap_from_dict(data, "bad.toml")
    with pytest.raises(ConfigError, match="cannot read Modbus register map"):
        load_regmap(tmp_path / "nope.toml")
    (tmp_path / "broken.toml").write_text("[ring\n")
    with pytest.raises(ConfigError, match="broken.toml: not valid TOML"):
        load_regmap(tmp_path / "broken.toml")


def test_map_without_arcs_says_so() -> None:
    data = {k: dict(v) for k, v in DEFAULT.items()}
    for k in ("arc_cw", "arc_ccw"):
        del data["kinds"][k]
    rmap = regmap_from_dict(data)
    assert not rmap.has_arcs
    with pytest.raises(ConfigError, match="no block kind 'arc_cw'"):
        encode_block(MotionBlock("arc_cw", line=3), 1, rmap)
