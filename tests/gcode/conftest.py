"""Helpers for the G-code tests."""

from __future__ import annotations

import pytest

from cellctl.errors import GcodeError
from cellctl.gcode import Interpreter


def _run(lines: list[str] | str, interp: Interpreter | None = None) -> tuple[Interpreter, list]:
    """Execute lines (a list or one multi-line string) on a fresh or given interpreter; all blocks."""
    it = interp or Interpreter()
    if isinstance(lines, str):
        lines = lines.strip().splitlines()
    blocks = []
    for n, line in enumerate(lines, 1):
        blocks += it.execute(line, n)
    return it, blocks


def _error_code(line: str, setup: list[str] | None = None) -> int | None:
    """The Grbl error code the line gets after the setup lines (None if accepted)."""
    it, _ = _run(setup or [])
    try:
        it.execute(line, 99)
    except GcodeError as err:
        return err.code
    return None


@pytest.fixture()
def run():  # type: ignore[no-untyped-def]
    """``run(lines, interp=None) -> (interpreter, blocks)``."""
    return _run


@pytest.fixture()
def error_code():  # type: ignore[no-untyped-def]
    """``error_code(line, setup=None) -> int | None``."""
    return _error_code
