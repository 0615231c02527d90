"""Test helpers for any test folder: a running simulator and a small line-oriented client.

``running_simulator(**config)`` is a context manager yielding a started
:class:`GrblSimulator` (its ``path`` is the pty to open); keyword arguments are
:class:`SimConfig` fields, e.g. ``running_simulator(time_scale=50, baud=115200)``.
``GrblClient`` is a minimal pyserial-based sender for tests that talk to the
simulator directly (real pty, real bytes).
"""

from __future__ import annotations

import contextlib
import time
from collections import deque
from collections.abc import Iterator
from typing import Any

import serial

from simulators.grbl.config import Faults, SimConfig
from simulators.grbl.simulator import GrblSimulator


@contextlib.contextmanager
def running_simulator(**config: Any) -> Iterator[GrblSimulator]:
    """Start a simulator with ``SimConfig(**config)``; stop it (and check it did not crash) on exit."""
    faults = config.pop("faults", None)
    cfg = SimConfig(**config)
    if faults is not None:
        cfg.faults = faults if isinstance(faults, Faults) else Faults(**faults)
    sim = GrblSimulator(cfg)
    sim.start()
    try:
        yield sim
    finally:
        sim.stop()
    if sim.error is not None:
        raise RuntimeError(f"grbl simulator thread crashed: {sim.error!r}") from sim.error


class GrblClient:
    """Reads ``\\r\\n``-terminated replies from a simulator port; writes raw bytes."""

    def __init__(self, path: str, timeout: float = 10.0, reset: bool = True) -> None:
        self.port = serial.Serial(path, 115200, timeout=0.05)
        self.timeout = timeout
        self._buf = b""
        self._backlog: deque[str] = deque()
        if reset:  # pyserial flushes input on open, so the power-up banner is gone: ask for a new one
            self.write(b"\x18")
            self.wait_for(lambda s: s.startswith("Grbl 1.1h"))

    def close(self) -> None:
        self.port.close()

    def __enter__(self) -> GrblClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def write(self, data: bytes | str) -> None:
        self.port.write(data.encode() if isinstance(data, str) else data)

    def readline(self, timeout: float | None = None) -> str | None:
        """One reply line without its line ending (empty lines skipped); None on timeout."""
        if self._backlog:
            return self._backlog.popleft()
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        while True:
            while b"\n" in self._buf:
                line, _, self._buf = self._buf.partition(b"\n")
                text = line.rstrip(b"\r").decode("ascii", "replace")
                if text:
                    return text
            if time.monotonic() > deadline:
                return None
            self._buf += self.port.read(max(1, self.port.in_waiting))

    def wait_for(self, pred: Any, timeout: float | None = None) -> list[str]:
        """Lines read until one satisfies ``pred`` (included last); AssertionError on timeout."""
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        seen: list[str] = []
        while True:
            line = self.readline(max(0.0, deadline - time.monotonic()))
            if line is None:
                raise AssertionError(f"timed out waiting; got {seen!r}")
            seen.append(line)
            if pred(line):
                return seen

    def command(self, line: str, timeout: float | None = None) -> list[str]:
        """Send-response: one line, the replies up to and including ``ok`` / ``error:N``."""
        self.write(line + "\n")
        return self.wait_for(lambda s: s == "ok" or s.startswith("error:"), timeout)

    def status(self, timeout: float | None = None) -> str:
        """Send ``?`` and return the next status report (other lines stay readable)."""
        self.write(b"?")
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        skipped: list[str] = []
        while True:
            line = self._read_wire(max(0.0, deadline - time.monotonic()))
            if line is None:
                self._backlog.extend(skipped)
                raise AssertionError(f"no status report; got {skipped!r}")
            if line.startswith("<"):
                self._backlog.extend(skipped)
                return line
            skipped.append(line)

    def _read_wire(self, timeout: float) -> str | None:
        saved, self._backlog = self._backlog, deque()
        try:
            return self.readline(timeout)
        finally:
            self._backlog = saved
