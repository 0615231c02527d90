"""Program lines as GRBL receives them: cleaned, length-checked, mapped to their source line.

The program is read lazily from disk (an iterator of lines), never loaded whole, so a
million-line file streams in constant memory.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from cellctl.errors import ConfigError, GcodeError
from cellctl.gcode import MAX_LINE_CHARS, clean_line

# MAX_LINE_CHARS: Grbl 1.1h's 80-byte line buffer keeps at most 79 characters after cleaning;
# a longer line gets error:11 (protocol.c: char_counter >= LINE_BUFFER_SIZE-1).


@dataclass(frozen=True)
class ProgramLine:
    """One line to send: ``text`` cleaned (no newline), ``source`` its 1-based line number in the file."""

    text: str
    source: int

    @property
    def wire(self) -> bytes:
        """The bytes on the wire, newline included."""
        return self.text.encode("ascii") + b"\n"

    @property
    def size(self) -> int:
        """Bytes this line occupies in the controller's RX buffer (newline included)."""
        return len(self.text) + 1


def clean_program(raw_lines: Iterable[str], name: str = "program", start: int = 1) -> Iterator[ProgramLine]:
    """Yield the non-empty cleaned lines of a program with their source line numbers.

    Comments, whitespace, ``%`` and blank lines are dropped (``cellctl.gcode.clean_line``);
    a line longer than 80 characters after cleaning, or one with non-ASCII characters,
    raises :class:`GcodeError` naming ``name`` and the source line.
    """
    for number, raw in enumerate(raw_lines, start):
        text = clean_line(raw)
        if not text:
            continue
        if len(text) > MAX_LINE_CHARS:
            raise GcodeError(f"{name}:{number}: line is {len(text)} characters after cleaning; "
                             f"Grbl 1.1h accepts at most {MAX_LINE_CHARS} (80-byte line buffer)", line=number, code=11)
        if not text.isascii():
            raise GcodeError(f"{name}:{number}: non-ASCII character in line", line=number, code=1)
        yield ProgramLine(text, number)


def read_program(path: str | Path) -> Iterator[ProgramLine]:
    """Lazily clean the G-code file at ``path`` (one line at a time; constant memory)."""
    p = Path(path)
    try:
        fh = p.open("r", encoding="utf-8", errors="replace", newline=None)
    except OSError as err:
        raise ConfigError(f"{p}: cannot read G-code program: {err.strerror}") from err
    with fh:
        yield from clean_program(fh, name=str(p))


def program_checksum(path: str | Path) -> str:
    """SHA-256 of the program file's bytes (hex), read in chunks."""
    h = hashlib.sha256()
    try:
        with Path(path).open("rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 16), b""):
                h.update(chunk)
    except OSError as err:
        raise ConfigError(f"{path}: cannot read G-code program: {err.strerror}") from err
    return h.hexdigest()


def count_program(path: str | Path) -> int:
    """Number of lines that will be sent (validates every line on the way)."""
    return sum(1 for _ in read_program(path))


#: line prefixes that write EEPROM or are '$' system commands: always sent send-response
_SYNC_PREFIXES = ("$", "G10L2", "G10L20", "G28.1", "G30.1")


def needs_sync(text: str) -> bool:
    """True for a cleaned line that must be sent send-response (settings, EEPROM writes).

    Grbl stops interrupts while writing EEPROM, so ``$x=val``, ``$N``, ``$RST``,
    ``G10 L2/L20``, ``G28.1`` and ``G30.1`` must wait for an empty RX buffer and their own
    ``ok`` before anything else is sent. ``$J=`` jogs are an exception (no EEPROM).
    """
    if text.startswith("$J="):
        return False
    body = text
    if body.startswith("N"):  # strip a leading N word
        i = 1
        while i < len(body) and (body[i].isdigit() or body[i] == "."):
            i += 1
        body = body[i:]
    if body.startswith("$"):
        return True
    return any(p in body for p in _SYNC_PREFIXES[1:])


__all__ = ["ProgramLine", "clean_program", "read_program", "program_checksum", "count_program",
           "needs_sync", "MAX_LINE_CHARS"]
