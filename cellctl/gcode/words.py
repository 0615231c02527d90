"""G-code text: cleaning a raw line and splitting it into words, with Grbl 1.1h's rules.

``clean_line`` is what a sender does before streaming (comments, whitespace, ``%``, upper case).
``firmware_line`` is what Grbl's ``protocol.c`` itself does with a received line (it keeps ``%``,
which the parser then rejects with ``error:1``), and reports a line buffer overflow.
``parse_words`` follows ``gc_execute_line`` step 2 and ``read_float`` (``nuts_bolts.c``): a word is
a letter ``A``-``Z`` and a number ``[+-]digits[.digits]`` with at least one digit; only the first
8 significant digits count (``MAX_INT_DIGITS``), as on the controller.
"""

from __future__ import annotations

import re

from cellctl.errors import GcodeError
from cellctl.gcode.codes import GRBL_ERROR_NAMES

#: Grbl's serial line buffer (``LINE_BUFFER_SIZE``); a cleaned line of this many characters or more
#: overflows it (only ``LINE_BUFFER_SIZE - 1`` = 79 characters are kept) and gets ``error:11``.
LINE_BUFFER_SIZE = 80
MAX_LINE_CHARS = LINE_BUFFER_SIZE - 1
MAX_INT_DIGITS = 8

_WORDS_RE = re.compile(r"(?:[A-Z][+-]?(?:\d+\.?\d*|\.\d+))*")
_WORD_RE = re.compile(r"([A-Z])([+-]?(?:\d+\.?\d*|\.\d+))")
_COMMENT_RE = re.compile(r"\([^)]*\)?|;.*")


def gcode_error(code: int, detail: str = "", line: int | None = None) -> GcodeError:
    """A :class:`GcodeError` for Grbl ``error:code``, one line: ``error:22 Undefined feed rate: G1 ... (line 7)``."""
    msg = f"error:{code} {GRBL_ERROR_NAMES.get(code, 'G-code error')}"
    if detail:
        msg += f": {detail}"
    if line:
        msg += f" (line {line})"
    return GcodeError(msg, line=line, code=code)


def clean_line(raw: str) -> str:
    """Strip ``(...)`` and ``;`` comments, whitespace, control characters, ``%`` and ``/``; upper-case.

    Returns ``""`` when nothing is left (a blank or comment-only line). An unclosed ``(`` comments
    out the rest of the line, as on Grbl.
    """
    if "(" in raw or ";" in raw:
        raw = _COMMENT_RE.sub("", raw)
    out = "".join(c for c in raw if c > " " and c not in "%/")
    return out.upper()


def firmware_line(raw: str) -> tuple[str, bool]:
    """Clean a received line exactly like Grbl 1.1h ``protocol_main_loop``.

    Returns ``(line, overflow)``: whitespace and control characters dropped, ``/`` (block delete)
    ignored, comments removed, lower case raised; ``%`` is kept (the parser answers ``error:1``).
    ``overflow`` is true when more than :data:`MAX_LINE_CHARS` characters remain (``error:11``).
    """
    out: list[str] = []
    paren = semi = overflow = False
    for c in raw:
        if paren:
            if c == ")":
                paren = False
            continue
        if semi:
            continue
        if c <= " " or c == "/":
            continue
        if c == "(":
            paren = True
        elif c == ";":
            semi = True
        elif len(out) >= MAX_LINE_CHARS:
            overflow = True
        else:
            out.append(c.upper() if "a" <= c <= "z" else c)
    return "".join(out), overflow


def read_float(line: str, pos: int) -> tuple[float, int] | None:
    """Grbl ``read_float``: parse a number at ``pos``; ``(value, next_pos)`` or ``None`` (no digits)."""
    n = len(line)
    i = pos
    neg = False
    if i < n and line[i] in "+-":
        neg = line[i] == "-"
        i += 1
    intval = 0
    exp = 0
    ndigit = 0
    decimal = False
    while i < n:
        c = line[i]
        if "0" <= c <= "9":
            ndigit += 1
            if ndigit <= MAX_INT_DIGITS:
                if decimal:
                    exp -= 1
                intval = intval * 10 + (ord(c) - 48)
            elif not decimal:
                exp += 1  # drop overflow digits, keep the magnitude
        elif c == "." and not decimal:
            decimal = True
        else:
            break
        i += 1
    if not ndigit:
        return None
    value = float(intval) * 10.0**exp if exp >= 0 else intval / 10.0 ** (-exp)
    return (-value if neg else value), i


def parse_words(line: str) -> list[tuple[str, float]]:
    """Split a cleaned line into ``(letter, value)`` words, in order.

    Raises :class:`GcodeError` with ``code=1`` (a character where a letter was expected, e.g. ``%``)
    or ``code=2`` (a letter without a valid number, e.g. ``X.`` or ``G``).
    """
    if _WORDS_RE.fullmatch(line):  # fast path: well-formed, short numbers parse exactly like read_float
        words = _WORD_RE.findall(line)
        if all(len(num) <= MAX_INT_DIGITS for _, num in words):
            return [(letter, float(num)) for letter, num in words]
    out: list[tuple[str, float]] = []
    i = 0
    n = len(line)
    while i < n:
        letter = line[i]
        if not ("A" <= letter <= "Z"):
            raise gcode_error(1, f"{letter!r} at column {i + 1} of {line!r}")
        got = read_float(line, i + 1)
        if got is None:
            raise gcode_error(2, f"{letter} has no valid number at column {i + 1} of {line!r}")
        value, i = got
        out.append((letter, value))
    return out


__all__ = ["clean_line", "firmware_line", "parse_words", "read_float", "gcode_error",
           "LINE_BUFFER_SIZE", "MAX_LINE_CHARS"]
