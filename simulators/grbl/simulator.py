"""``GrblSimulator``: the controller on a pty, driven by one thread in simulated time.

The thread waits for input on the pty master (at most ``tick`` wall seconds),
turns the wall time that passed into ``time_scale`` times as much simulated time,
feeds received bytes to the controller and writes what it says. Stalls and link
closing (fault injection) happen here, at the I/O edge.
"""

from __future__ import annotations

import logging
import threading
import time
from types import TracebackType
from typing import Any

from cellctl.errors import DeviceError

from simulators.grbl.config import Faults, SimConfig
from simulators.grbl.controller import GrblController
from simulators.grbl.execlog import ExecutedLog
from simulators.grbl.link import PtyLink

log = logging.getLogger(__name__)

#: a wall-clock gap longer than this (s) is not turned into simulated time (host suspended, debugger)
MAX_WALL_GAP = 0.25
#: the firmware's serial TX buffer, bytes (serial.h TX_BUFFER_SIZE)
TX_BUFFER_SIZE = 104
#: how long (wall s) an idle simulator sleeps when no byte arrives
IDLE_WAIT = 0.02


class GrblSimulator:
    """A Grbl 1.1h controller on a pseudo-terminal. ``start()`` returns the slave path."""

    def __init__(self, config: SimConfig | None = None) -> None:
        self.config = config if config is not None else SimConfig()
        self.config.validate()
        self.faults: Faults = self.config.faults
        self._log = ExecutedLog(self.config.executed_log, keep=self.config.keep_executed)
        self.controller = GrblController(self.config, self._log, self.faults)
        self.link: PtyLink | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self.error: BaseException | None = None
        self._snapshot: dict[str, Any] = {}

    # ------------------------------------------------------------------ public API
    @property
    def path(self) -> str:
        if self.link is None:
            raise DeviceError("simulator not started")
        return self.link.path

    @property
    def executed(self) -> list[dict[str, Any]]:
        """Executed-block records so far (a copy; same objects as the JSONL log lines)."""
        return self._log.snapshot()

    def snapshot(self) -> dict[str, Any]:
        """State, position (machine mm), counters as of the last loop pass."""
        with self._lock:
            return dict(self._snapshot)

    @property
    def link_closed(self) -> bool:
        return self.link is None or self.link.closed

    def start(self) -> str:
        """Open the pty, send the power-up banner and start the thread; returns the slave path."""
        if self._thread is not None:
            raise DeviceError("simulator already started")
        self.link = PtyLink(self.config.baud, self.config.link)
        self.link.write(self.controller.take_output(), unpaced=True)  # power-up banner, before anyone can open the port
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="grbl-sim", daemon=True)
        self._thread.start()
        log.info("Grbl simulator on %s (time scale %g)", self.link.path, self.config.time_scale)
        return self.link.path

    def stop(self) -> None:
        """Stop the thread, close the pty (and symlink) and the executed log."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
            self._thread = None
        if self.link is not None:
            self.link.close()
        self._log.close()

    def wait(self, predicate: Any, timeout: float = 10.0, interval: float = 0.005) -> bool:
        """Poll ``predicate(snapshot)`` until true or ``timeout`` wall seconds; returns the result."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate(self.snapshot()):
                return True
            time.sleep(interval)
        return bool(predicate(self.snapshot()))

    def __enter__(self) -> GrblSimulator:
        self.start()
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None) -> None:
        self.stop()

    # ------------------------------------------------------------------ the loop
    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as err:  # keep the reason for tests; the link goes down like a crash
            self.error = err
            log.exception("grbl simulator crashed")
            if self.link is not None:
                self.link.close()

    def _loop(self) -> None:
        link = self.link
        assert link is not None
        ctl = self.controller
        tick = self.config.tick
        stall_until: float | None = None
        last = time.monotonic()
        link.write(ctl.take_output())
        self._publish()
        while not self._stop.is_set():
            stalled = stall_until is not None
            if link.closed:
                time.sleep(tick)
            elif stalled or link.pending_output:
                time.sleep(tick / 2)
            else:  # input wakes us at once; an idle controller needs no fine time steps
                link.wait_readable(tick if ctl.time_critical() else IDLE_WAIT)
            now = time.monotonic()
            wall = min(now - last, MAX_WALL_GAP)
            last = now
            dt = wall * self.config.time_scale  # may be changed at run time
            link.tick(dt)
            if stall_until is not None and now >= stall_until:
                stall_until = None
                ctl.stalled = False
            if stall_until is None and not link.closed:
                data = link.read()
                if data:
                    ctl.receive(data)
            # serial_write() blocks the firmware's main loop while its 104-byte TX buffer is full
            ctl.tx_full = link.baud is not None and link.pending_output >= TX_BUFFER_SIZE
            ctl.step(dt)
            if ctl.stall_request is not None:
                stall_until = now + ctl.stall_request
                ctl.stall_request = None
                ctl.stalled = True
            out = ctl.take_output()
            if out:
                link.write(out)
            else:
                link.flush()
            if ctl.close_requested and not link.closed:
                self._close_link(link)
            self._publish()

    def _close_link(self, link: PtyLink) -> None:
        deadline = time.monotonic() + 2.0
        while link.pending_output and time.monotonic() < deadline:
            link.tick(0.01 * self.config.time_scale)
            link.flush()
            time.sleep(0.001)
        # let the client read the last reply before the port vanishes (a hang-up discards unread input);
        # the pty hands bytes to the slave side asynchronously, hence the short settle first
        time.sleep(0.05)
        while link.unread_by_client() and time.monotonic() < deadline:
            time.sleep(0.002)
        link.close()
        log.info("fault: link closed after line %d", self.controller.lines_received)

    def _publish(self) -> None:
        snap = self.controller.snapshot()
        snap["link_closed"] = self.link_closed
        with self._lock:
            self._snapshot = snap
