"""The executed-block log: the ground truth of what the simulated machine did.

One JSON object per executed program block (an arc is one record however many
chords it took), appended and flushed the moment the block completes::

    {"line": 12, "start": [x, y, z], "end": [x, y, z], "mode": "G1", "feed": 400.0, "wco": [..]}

``start``/``end`` are machine coordinates (mm), ``feed`` mm/min (0 for rapids),
``line`` the count of lines received (1-based) or the block's N word. A block cut
short by a reset, a jog cancel or a soft-limit stop has ``"partial": true`` and
``end`` = where the machine stopped. Jog moves have ``mode`` ``"$J"``; dwells ``"G4"``
with ``"dwell"`` seconds.
"""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path
from typing import Any, TextIO

from cellctl.errors import ConfigError


def _r(p: tuple[float, float, float] | list[float]) -> list[float]:
    return [round(float(v), 6) for v in p]


def make_record(line: int, start: tuple[float, float, float], end: tuple[float, float, float], mode: str,
                feed: float, wco: tuple[float, float, float], partial: bool = False,
                dwell: float | None = None) -> dict[str, Any]:
    """One log record (positions rounded to 1 nm)."""
    rec: dict[str, Any] = {"line": int(line), "start": _r(start), "end": _r(end), "mode": mode,
                           "feed": round(float(feed), 6), "wco": _r(wco)}
    if dwell is not None:
        rec["dwell"] = dwell
    if partial:
        rec["partial"] = True
    return rec


class ExecutedLog:
    """In-memory list (``records``, unless ``keep`` is False) plus an optional JSONL file, flushed per record."""

    def __init__(self, path: str | os.PathLike[str] | None = None, keep: bool = True) -> None:
        self.records: list[dict[str, Any]] = []
        self.keep = keep
        self.count = 0
        self._lock = threading.Lock()
        self._fh: TextIO | None = None
        self.path = Path(path) if path is not None else None
        if self.path is not None:
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._fh = self.path.open("w", encoding="utf-8")
            except OSError as err:
                raise ConfigError(f"{self.path}: cannot open executed-block log: {err.strerror}") from err

    def append(self, record: dict[str, Any]) -> None:
        with self._lock:
            self.count += 1
            if self.keep:
                self.records.append(record)
            if self._fh is not None:
                self._fh.write(json.dumps(record) + "\n")
                self._fh.flush()

    def snapshot(self) -> list[dict[str, Any]]:
        with self._lock:
            return list(self.records)

    def close(self) -> None:
        with self._lock:
            if self._fh is not None:
                self._fh.close()
                self._fh = None
