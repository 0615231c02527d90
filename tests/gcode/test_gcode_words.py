"""Line cleaning and word parsing against Grbl 1.1h's protocol.c / read_float rules."""

from __future__ import annotations

import pytest
from hypothesis import given, settings, strategies as st

from cellctl.errors import GcodeError
from cellctl.gcode import GRBL_ALARMS, GRBL_ERRORS, clean_line, firmware_line, parse_words
from cellctl.gcode.words import MAX_LINE_CHARS, read_float


@pytest.mark.parametrize("raw, clean", [
    ("g1 x10 (comment) y-2.5 ; tail", "G1X10Y-2.5"),
    ("%", ""),
    ("   ", ""),
    ("(only a comment)", ""),
    ("G0 X1 (unclosed comment", "G0X1"),
    ("/G1 X1\r\n", "G1X1"),
    ("N10 G1 X1\tY2", "N10G1X1Y2"),
    ("G1 X1 (a) Y2 (b) Z3", "G1X1Y2Z3"),
])
def test_clean_line(raw: str, clean: str) -> None:
    assert clean_line(raw) == clean


def test_firmware_line_keeps_percent_and_reports_overflow() -> None:
    assert firmware_line("%") == ("%", False)
    assert firmware_line("g1 x1 ; c") == ("G1X1", False)
    ok = "X" + "1" * (MAX_LINE_CHARS - 1)
    assert firmware_line(ok) == (ok, False)
    assert firmware_line(ok + "2")[1] is True


def test_parse_words_basic() -> None:
    assert parse_words("G1X-1.5Y+.25F300.") == [("G", 1.0), ("X", -1.5), ("Y", 0.25), ("F", 300.0)]
    assert parse_words("") == []


@pytest.mark.parametrize("line, code", [
    ("%", 1), ("G1X1.2.3", 1), ("1X", 1), ("G1 X1", 1),
    ("X.", 2), ("G", 2), ("X-", 2), ("X+-1", 2), ("G1X", 2), ("X--1", 2),
])
def test_parse_errors(line: str, code: int) -> None:
    with pytest.raises(GcodeError) as info:
        parse_words(line)
    assert info.value.code == code


def test_read_float_keeps_eight_significant_digits() -> None:
    assert read_float("123456789", 0) == (123456780.0, 9)
    assert read_float("1.23456789", 0)[0] == pytest.approx(1.2345678, abs=1e-12)
    assert read_float("0.000000015", 0)[0] == 0.0  # nine digits after the point: the 1 is dropped


@settings(deadline=None)
@given(st.lists(st.tuples(st.sampled_from("GMXYZIJKFSNPRT"),
                          st.decimals(min_value=-9999, max_value=9999, places=3, allow_nan=False)),
                max_size=8))
def test_parse_round_trip(words: list) -> None:
    text = "".join(f"{letter}{value}" for letter, value in words)
    parsed = parse_words(clean_line(" ".join(f"{l.lower()} {v}" for l, v in words)))
    assert parsed == [(letter, float(value)) for letter, value in words]
    assert parse_words(text) == parsed


@settings(deadline=None)
@given(st.text(alphabet="gx1. ()%;\t-", max_size=30))
def test_clean_output_is_parseable_or_fails_with_code_1_or_2(raw: str) -> None:
    line = clean_line(raw)
    assert " " not in line and "(" not in line and line == line.upper()
    try:
        parse_words(line)
    except GcodeError as err:
        assert err.code in (1, 2)


def test_error_and_alarm_tables_cover_grbl_11h() -> None:
    assert set(GRBL_ERRORS) == set(range(1, 18)) | set(range(20, 39))
    assert set(GRBL_ALARMS) == set(range(1, 10))
    assert "feed rate" in GRBL_ERRORS[22].lower()
    assert "travel" in GRBL_ALARMS[2].lower()
