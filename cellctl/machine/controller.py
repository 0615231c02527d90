"""MachineController: what a UI (the CLI, the terminal UI) holds.

Intents in (start, hold, resume, stop, jog, override, unlock, home, rearm), a frozen
:class:`MachineSnapshot` out. The controller owns its backend (and so the link) and runs the
backend's loop on its own thread; intents are queued to that thread and return a
:class:`concurrent.futures.Future` the caller may wait on or ignore. A slow UI never slows
the stream: it only reads snapshots.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

from cellctl.errors import CellError, DeviceTimeout, LinkLost
from cellctl.machine.backend import MachineBackend
from cellctl.machine.snapshot import Job, MachineSnapshot

log = logging.getLogger("cellctl.machine")

#: s between snapshots while nothing is asked of the controller (a UI renders far slower)
PUBLISH_EVERY_S = 0.005


class MachineController:
    """Runs a :class:`MachineBackend` on its own thread; thread-safe."""

    def __init__(self, backend: MachineBackend) -> None:
        self.backend = backend
        self._intents: queue.Queue[tuple[Callable[[], Any], Future[Any]]] = queue.Queue()
        self._snap = MachineSnapshot()
        self._snap_lock = threading.Lock()
        self._changed = threading.Condition(self._snap_lock)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.fatal: BaseException | None = None

    # ------------------------------------------------------------ lifecycle
    def open(self) -> MachineSnapshot:
        """Connect (on the caller's thread, so errors surface here), then start the loop thread."""
        self.backend.connect()
        self._stop.clear()
        self._publish()
        self._thread = threading.Thread(target=self._run, name="machine-controller", daemon=True)
        self._thread.start()
        return self.snapshot()

    @property
    def is_open(self) -> bool:
        """True while the loop thread runs (between :meth:`open` and :meth:`close`)."""
        return self._thread is not None and self._thread.is_alive() and not self._stop.is_set()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.backend.close()
        self._publish()

    def __enter__(self) -> MachineController:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _run(self) -> None:
        last_pub = 0.0
        while not self._stop.is_set():
            acted = False
            try:
                while True:
                    try:
                        fn, fut = self._intents.get_nowait()
                    except queue.Empty:
                        break
                    acted = True
                    if fut.set_running_or_notify_cancel():
                        try:
                            result = fn()
                        except BaseException as err:  # handed to the caller through the future
                            fut.set_exception(err)
                        else:
                            self._publish()           # a caller woken by the future sees the intent's effect
                            fut.set_result(result)
                self.backend.service(time.monotonic())
            except LinkLost as err:
                self._on_lost(err)
            except CellError as err:
                log.warning("machine: %s", err)
                if isinstance(err, DeviceTimeout):
                    self._on_lost(LinkLost(str(err)))
            except Exception as err:  # a bug must not leave a UI staring at "Run" forever
                log.exception("machine controller loop failed")
                self.fatal = err
                self._on_lost(LinkLost(f"internal error in the controller loop: {type(err).__name__}: {err}"))
            now = time.monotonic()
            if acted or now - last_pub >= PUBLISH_EVERY_S:   # snapshots are cheap, but not free at 1 kHz
                self._publish()
                last_pub = now

    def _on_lost(self, err: LinkLost) -> None:
        handler = getattr(self.backend, "on_link_lost", None)
        if handler is not None:
            handler(err)

    def _publish(self) -> None:
        snap = self.backend.snapshot()
        with self._changed:
            self._snap = snap
            self._changed.notify_all()

    # -------------------------------------------------------------- output
    def snapshot(self) -> MachineSnapshot:
        """The latest consistent snapshot (never blocks on the link)."""
        with self._snap_lock:
            return self._snap

    def wait(self, predicate: Callable[[MachineSnapshot], bool], timeout: float) -> MachineSnapshot:
        """Block until ``predicate(snapshot)`` holds; :class:`DeviceTimeout` after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        with self._changed:
            while not predicate(self._snap):
                left = deadline - time.monotonic()
                if left <= 0:
                    raise DeviceTimeout(f"machine: condition not reached within {timeout:g} s "
                                        f"(state {self._snap.state}, job {self._snap.job})")
                self._changed.wait(min(left, 0.1))
            return self._snap

    # ------------------------------------------------------------- intents
    def submit(self, fn: Callable[[], Any]) -> Future[Any]:
        """Run ``fn`` on the controller thread; the future carries its result or error."""
        fut: Future[Any] = Future()
        if self._thread is None or not self._thread.is_alive():
            try:
                fut.set_result(fn())
            except BaseException as err:
                fut.set_exception(err)
            return fut
        self._intents.put((fn, fut))
        self.backend.wake()
        return fut

    def start(self, job: Job) -> Future[Any]:
        return self.submit(lambda: self.backend.start(job))

    def hold(self) -> Future[Any]:
        return self.submit(self.backend.hold)

    def resume(self) -> Future[Any]:
        return self.submit(self.backend.resume)

    def stop(self) -> Future[Any]:
        return self.submit(self.backend.stop)

    def reset(self) -> Future[Any]:
        return self.submit(self.backend.reset)

    def jog(self, dx: float, dy: float, dz: float, feed: float) -> Future[Any]:
        return self.submit(lambda: self.backend.jog(dx, dy, dz, feed))

    def jog_cancel(self) -> Future[Any]:
        return self.submit(self.backend.jog_cancel)

    def override(self, kind: str, percent: int) -> Future[Any]:
        return self.submit(lambda: self.backend.override(kind, percent))

    def unlock(self) -> Future[Any]:
        return self.submit(self.backend.unlock)

    def home(self) -> Future[Any]:
        return self.submit(self.backend.home)

    def zero(self, axes: str = "XYZ") -> Future[Any]:
        return self.submit(lambda: self.backend.zero(axes))

    def rearm(self) -> Future[Any]:
        return self.submit(self.backend.rearm)


__all__ = ["MachineController"]
