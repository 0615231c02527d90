"""The streaming decision core: which program line to send next, and what each response means.

Pure and single-threaded: program lines in, decisions out; no port, no clock. Character
counting by default; lines that write EEPROM or are ``$`` commands are sent send-response
(only into an empty buffer, nothing after them until their ``ok``). The first ``error:N``
halts the stream unless ``stop_on_error`` is off (check mode).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

from drivers.grbl.program import ProgramLine, needs_sync
from drivers.grbl.window import CharWindow


@dataclass(frozen=True)
class Ack:
    """A response matched to its line: ``ok`` (``code`` None) or ``error:code``."""

    line: ProgramLine
    ok: bool
    code: int | None = None
    lost: bool = False   # recovered: the controller went idle without ever answering this line


class Streamer:
    """Character-counting (and send-response where required) scheduling of program lines."""

    def __init__(self, lines: Iterable[ProgramLine], rx_size: int = 128, stop_on_error: bool = True,
                 send_response: bool = False) -> None:
        self._lines: Iterator[ProgramLine] = iter(lines)
        self._peek: ProgramLine | None = None
        self.window: CharWindow[ProgramLine] = CharWindow(rx_size)
        self.stop_on_error = stop_on_error
        self.send_response = send_response   # every line waits for its own ok (slow; for comparison)
        self.sent = 0
        self.acked = 0
        self.bytes_sent = 0
        self.errors: list[Ack] = []
        self.lost_acks: list[ProgramLine] = []
        self.exhausted = False
        self.halted: str | None = None
        self.last_acked: ProgramLine | None = None
        self._sync_wait = False

    # ---------------------------------------------------------------- sending
    def _peek_line(self) -> ProgramLine | None:
        if self._peek is None and not self.exhausted:
            try:
                self._peek = next(self._lines)
            except StopIteration:
                self.exhausted = True
        return self._peek

    def next_line(self) -> ProgramLine | None:
        """The line to send now, or ``None`` (window full, awaiting a send-response ``ok``, halted, done).

        Raises :class:`GcodeError` for a line that could never fit the RX buffer.
        """
        if self.halted is not None or self._sync_wait:
            return None
        line = self._peek_line()
        if line is None:
            return None
        self.window.check_size(line.size, where=f"line {line.source}")
        if (self.send_response or needs_sync(line.text)) and not self.window.is_empty():
            return None
        if not self.window.fits(line.size):
            return None
        return line

    def mark_sent(self, line: ProgramLine) -> None:
        """Record that ``line`` (the one :meth:`next_line` returned) went out."""
        if line is not self._peek:
            raise RuntimeError("mark_sent: not the line next_line() returned")
        self.window.push(line, line.size)
        self._peek = None
        self.sent += 1
        self.bytes_sent += line.size
        if needs_sync(line.text):
            self._sync_wait = True

    # -------------------------------------------------------------- responses
    def on_response(self, ok: bool, code: int | None = None) -> Ack:
        """Match an ``ok`` / ``error:code`` to the oldest unacknowledged line.

        Raises :class:`LookupError` when nothing is in flight (an unexpected response).
        """
        line = self.window.ack()
        if self.window.is_empty():
            self._sync_wait = False
        self.acked += 1
        self.last_acked = line
        ack = Ack(line, ok, None if ok else code)
        if not ok:
            self.errors.append(ack)
            if self.stop_on_error and self.halted is None:
                self.halted = f"error:{code} on line {line.source}"
        return ack

    def recover_lost_ack(self) -> Ack | None:
        """The controller is idle yet lines are unanswered: count the oldest as answered (its ``ok`` was lost)."""
        if self.window.is_empty():
            return None
        line = self.window.ack()
        if self.window.is_empty():
            self._sync_wait = False
        self.lost_acks.append(line)
        self.last_acked = line
        return Ack(line, True, None, lost=True)

    def halt(self, reason: str) -> None:
        """Stop sending (alarm, link lost, operator stop). The first reason is kept."""
        if self.halted is None:
            self.halted = reason

    def flush_after_reset(self) -> list[ProgramLine]:
        """A controller reset dropped everything in its buffers: forget the in-flight lines."""
        self._sync_wait = False
        return self.window.clear()

    # ------------------------------------------------------------------ state
    @property
    def in_flight(self) -> int:
        return len(self.window)

    @property
    def done(self) -> bool:
        """Every line sent and answered."""
        self._peek_line()
        return self.exhausted and self._peek is None and self.window.is_empty()

    @property
    def all_sent(self) -> bool:
        self._peek_line()
        return self.exhausted and self._peek is None


__all__ = ["Ack", "Streamer"]
