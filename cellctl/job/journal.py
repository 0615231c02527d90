"""The job journal: an append-only record on disk of what was streamed, for crash-safe resume.

One text file per job folder, ``DIR/journal.log``; each record is one line. Records are handed
to the OS with one ``os.write`` per burst, and the ``S`` (sent) records of a burst always before
its bytes go to the port, so a killed sender loses nothing that reached the wire; they are
``fsync``'d in batches (every ``fsync_every_s`` s or ``fsync_every_n`` records), so a host power
loss loses at most one batch. Records (line numbers are source lines of the program file):

    H {json}              header: program path, sha256, lines_total, work offsets, start time
    S n                   line n is about to be written to the port (write-ahead)
    A n                   line n acknowledged ``ok``
    E n code              line n answered ``error:code``
    M n {json}            modal state after line n (written when it changes)
    P n x y z state       a status report: machine position (mm) while line n was the last acked
    R n {json}            a resume began at line n (re-entry lines follow, not journalled)
    END state message     the streaming session ended (finished, error, alarm, link lost, stopped)

Nothing is kept per line in memory: reading the journal back is a single pass that keeps only
the latest values (:func:`read_journal`).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from cellctl.errors import JournalError
from cellctl.gcode import Interpreter, ModalState
from drivers.grbl.program import ProgramLine

JOURNAL_NAME = "journal.log"
Vec3 = tuple[float, float, float]


class JobJournal:
    """Writes the journal; also a :class:`~cellctl.machine.snapshot.JobObserver`."""

    def __init__(self, directory: str | Path, header: dict[str, Any] | None = None, fsync_every_s: float = 0.5,
                 fsync_every_n: int = 500, interpreter: Interpreter | None = None, append: bool = False) -> None:
        self.dir = Path(directory)
        self.path = self.dir / JOURNAL_NAME
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            flags = os.O_WRONLY | os.O_CREAT | (os.O_APPEND if append else os.O_TRUNC)
            self._fd = os.open(self.path, flags, 0o644)
        except OSError as err:
            raise JournalError(f"{self.path}: cannot write the job journal: {err.strerror}") from err
        self._every_s, self._every_n = fsync_every_s, fsync_every_n
        self._pending = 0
        self._buf = bytearray()
        self._last_sync = time.monotonic()
        self._interp = interpreter
        self._modal: ModalState | None = interpreter.state if interpreter else None
        if header is not None:
            self._write("H " + json.dumps(header, sort_keys=True))
            self.sync()

    # ---------------------------------------------------------------- writing
    def _write(self, record: str) -> None:
        self._buf += (record + "\n").encode("utf-8")
        self._pending += 1
        if len(self._buf) > 1 << 16:
            self.flush()

    def flush(self) -> None:
        """Hand buffered records to the OS with one ``write`` (they then survive a killed process);
        ``fsync`` every ``fsync_every_s`` s or ``fsync_every_n`` records."""
        if self._buf:
            try:
                os.write(self._fd, self._buf)
            except OSError as err:
                raise JournalError(f"{self.path}: cannot write the job journal: {err.strerror}") from err
            self._buf.clear()
        if self._pending >= self._every_n or time.monotonic() - self._last_sync >= self._every_s:
            self.sync()

    def sync(self) -> None:
        """fsync what was written."""
        if self._buf:
            try:
                os.write(self._fd, self._buf)
            except OSError as err:
                raise JournalError(f"{self.path}: cannot write the job journal: {err.strerror}") from err
            self._buf.clear()
        try:
            os.fsync(self._fd)
        except OSError as err:
            raise JournalError(f"{self.path}: cannot sync the job journal: {err.strerror}") from err
        self._pending = 0
        self._last_sync = time.monotonic()

    def close(self) -> None:
        if self._fd >= 0:
            self.sync()
            os.close(self._fd)
            self._fd = -1

    def on_sent(self, line: ProgramLine) -> None:
        if line.source > 0:
            self._write(f"S {line.source}")

    def on_ack(self, line: ProgramLine, ok: bool, code: int | None) -> None:
        if line.source <= 0:
            return
        if not ok:
            self._write(f"E {line.source} {code if code is not None else -1}")
            return
        self._write(f"A {line.source}")
        if self._interp is not None and not (line.text.startswith("$") and not line.text.startswith("$J=")):
            try:
                self._interp.execute(line.text, line.source)
            except Exception:  # the controller accepted it; our model did not: keep the last state
                return
            state = self._interp.state
            if state != self._modal:
                self._modal = state
                self._write(f"M {line.source} " + json.dumps(asdict(state), sort_keys=True))

    def on_position(self, line: int, mpos: Vec3, state: str) -> None:
        self._write(f"P {line} {mpos[0]:.4f} {mpos[1]:.4f} {mpos[2]:.4f} {state}")

    def on_end(self, job_state: str, message: str) -> None:
        self._write(f"END {job_state} {message}".replace("\n", " "))
        self.sync()

    def on_resume(self, line: int, info: dict[str, Any]) -> None:
        self._write(f"R {line} " + json.dumps(info, sort_keys=True))
        self.sync()


@dataclass
class JournalSummary:
    """What a journal says, reduced to the latest values (constant memory)."""

    header: dict[str, Any]
    last_sent: int = 0
    last_acked: int = 0
    acked_count: int = 0
    errors: list[tuple[int, int]] = field(default_factory=list)
    modal: ModalState | None = None
    modal_line: int = 0
    last_position: tuple[int, Vec3, str] | None = None
    ended: str | None = None       # job state of the last END record, if the last session ended
    end_message: str = ""
    resumes: int = 0


def read_journal(directory: str | Path) -> JournalSummary:
    """Read ``DIR/journal.log`` in one pass; :class:`JournalError` when missing or corrupt.

    A torn last record (a crash mid-write) is ignored.
    """
    path = Path(directory) / JOURNAL_NAME
    try:
        fh = path.open("r", encoding="utf-8", errors="replace")
    except OSError as err:
        raise JournalError(f"{path}: no job journal to resume from: {err.strerror}") from err
    summary: JournalSummary | None = None
    with fh:
        for number, raw in enumerate(fh, 1):
            if not raw.endswith("\n"):
                break   # torn final record
            tag, _, rest = raw.rstrip("\n").partition(" ")
            try:
                if tag == "H":
                    summary = JournalSummary(header=json.loads(rest))
                    continue
                if summary is None:
                    raise JournalError(f"{path}:{number}: journal does not start with a header")
                if tag == "S":
                    summary.last_sent = int(rest)
                elif tag == "A":
                    summary.last_acked = int(rest)
                    summary.acked_count += 1
                elif tag == "E":
                    n, code = rest.split()
                    summary.last_acked = int(n)
                    summary.errors.append((int(n), int(code)))
                elif tag == "M":
                    n, _, js = rest.partition(" ")
                    summary.modal_line = int(n)
                    summary.modal = ModalState(**json.loads(js))
                elif tag == "P":
                    n, x, y, z, state = rest.split()
                    summary.last_position = (int(n), (float(x), float(y), float(z)), state)
                elif tag == "R":
                    summary.resumes += 1
                    summary.ended = None
                elif tag == "END":
                    state, _, msg = rest.partition(" ")
                    if state == "link":          # "link lost" is two words
                        extra, _, msg = msg.partition(" ")
                        state = f"{state} {extra}"
                    summary.ended, summary.end_message = state, msg
                else:
                    raise JournalError(f"{path}:{number}: unknown journal record {tag!r}")
            except (ValueError, TypeError) as err:
                raise JournalError(f"{path}:{number}: corrupt journal record: {raw.strip()[:60]!r}") from err
    if summary is None:
        raise JournalError(f"{path}: empty job journal")
    return summary


__all__ = ["JobJournal", "JournalSummary", "read_journal", "JOURNAL_NAME"]
