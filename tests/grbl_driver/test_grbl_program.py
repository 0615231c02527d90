"""Program cleaning, line-length limits and send-response classification (no port)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from cellctl.errors import GcodeError
from drivers.grbl.program import MAX_LINE_CHARS, clean_program, needs_sync, program_checksum, read_program


def test_clean_program_drops_comments_blank_and_percent_and_keeps_source_lines() -> None:
    raw = ["%", "(header)", "g21 g90 ; mm", "", "  G1 X1.5 (cut) Y2 F400", "%"]
    out = list(clean_program(raw))
    assert [(p.text, p.source) for p in out] == [("G21G90", 3), ("G1X1.5Y2F400", 5)]
    assert out[1].wire == b"G1X1.5Y2F400\n" and out[1].size == 13


def test_overlong_line_is_an_error_naming_the_source_line() -> None:
    long = "G1X" + "1" * (MAX_LINE_CHARS)
    with pytest.raises(GcodeError) as info:
        list(clean_program(["G21", "(c)", long], name="part.nc"))
    assert info.value.line == 3 and "part.nc:3" in str(info.value)


def test_line_of_exactly_the_limit_is_accepted() -> None:
    text = "G1X" + "1" * (MAX_LINE_CHARS - 3)
    assert [p.text for p in clean_program([text])] == [text]


@given(st.lists(st.text(alphabet="GXYZF0123456789. ;()%\t", max_size=40), max_size=30))
def test_cleaned_lines_have_no_spaces_comments_or_percent(lines: list[str]) -> None:
    prev = 0
    for p in clean_program(lines):
        assert p.text and " " not in p.text and "%" not in p.text and ";" not in p.text and "(" not in p.text
        assert p.source > prev
        prev = p.source


def test_read_program_is_lazy_and_checksum_stable(tmp_path) -> None:
    f = tmp_path / "p.nc"
    f.write_text("G21\nG1X1F100\n")
    it = read_program(f)
    assert next(it).text == "G21"
    assert program_checksum(f) == program_checksum(f) and len(program_checksum(f)) == 64


@pytest.mark.parametrize("text,sync", [
    ("$$", True), ("$110=500", True), ("$N0=G54", True), ("$RST=$", True), ("$X", True), ("$H", True),
    ("G10L2P1X0Y0", True), ("G10L20P1X0", True), ("G28.1", True), ("G30.1", True), ("N10G10L2P1X1", True),
    ("$J=G91X1F100", False), ("G1X10F100", False), ("G28", False), ("G10L20", True), ("M3S1000", False),
])
def test_needs_sync(text: str, sync: bool) -> None:
    assert needs_sync(text) is sync
