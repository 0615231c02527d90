"""The surface every machine link offers the :class:`MachineController` (GRBL is one; a Modbus
cutter can be another). All methods are called on the controller's own thread only.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

from cellctl.machine.snapshot import Job, MachineSnapshot


class MachineBackend(ABC):
    """A controller link driven by :class:`~cellctl.machine.controller.MachineController`."""

    @abstractmethod
    def connect(self) -> None:
        """Open the link and handshake; raise :class:`DeviceError` when no controller answers."""

    @abstractmethod
    def close(self) -> None: ...

    @abstractmethod
    def service(self, now: float) -> None:
        """One turn of the work loop (read responses, send what may be sent, poll status).

        Blocks at most a few tens of ms. ``now`` is ``time.monotonic()``.
        """

    @abstractmethod
    def snapshot(self) -> MachineSnapshot: ...

    # intents ---------------------------------------------------------------
    @abstractmethod
    def start(self, job: Job) -> None: ...

    @abstractmethod
    def hold(self) -> None: ...

    @abstractmethod
    def resume(self) -> None: ...

    @abstractmethod
    def stop(self) -> None:
        """Stop the job and flush the controller's buffers (position is kept)."""

    @abstractmethod
    def reset(self) -> None:
        """Soft-reset the controller."""

    @abstractmethod
    def jog(self, dx: float, dy: float, dz: float, feed: float) -> None:
        """Incremental jog by (dx, dy, dz) mm at ``feed`` mm/min."""

    @abstractmethod
    def jog_cancel(self) -> None: ...

    @abstractmethod
    def override(self, kind: str, percent: int) -> None:
        """Set the ``feed`` / ``rapid`` / ``spindle`` override to ``percent``."""

    @abstractmethod
    def unlock(self) -> None: ...

    @abstractmethod
    def home(self) -> None: ...

    @abstractmethod
    def rearm(self) -> None:
        """After a lost link: reconnect; nothing is sent before the operator calls this."""

    def wake(self) -> None:
        """Called from another thread when an intent is queued: cut short a wait in :meth:`service`."""

    def busy(self) -> bool:
        """True while a job or command still needs service (the controller keeps polling)."""
        return False


__all__ = ["MachineBackend"]
