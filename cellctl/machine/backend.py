"""The surface every machine backend offers the :class:`MachineController`: GRBL
(:mod:`cellctl.machine.grbl`), a Modbus cutter (:mod:`cellctl.machine.modbus`) and the VFD spindle
gate around either (:mod:`cellctl.machine.spindle_gate`). All methods are called on the controller's
own thread only. Positions mm.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cellctl.errors import DeviceError
from cellctl.machine.snapshot import Job, MachineSnapshot

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class MachineInfo:
    """What the controller says about itself before a job: firmware, settings, work offsets (machine mm)."""

    version: str = ""
    settings: dict[int, float] = field(default_factory=dict)   # GRBL $$ (empty for a Modbus cutter)
    wcs: dict[str, Vec3] = field(default_factory=dict)          # "G54".."G59" -> offset
    g92: Vec3 = (0.0, 0.0, 0.0)


class MachineBackend(ABC):
    """A controller link driven by :class:`~cellctl.machine.controller.MachineController`."""

    #: "grbl" | "modbus": which kind of controller (the machine profile's ``controller``)
    kind: str = ""
    #: where the controller is (port path or URL)
    url: str = ""
    #: True when the controller's own counters say where a journalled job is (Modbus); False when the
    #: host plans the resume from the journal and the machine position (GRBL, cellctl.job.resume)
    resumes_itself: bool = False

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

    def zero(self, axes: str = "XYZ") -> Any:
        """Make the current position the G54 work zero of ``axes`` (a subset of "XYZ")."""
        raise DeviceError(f"{self.url}: this controller cannot set a work zero")

    # job support (defaults suit a backend without them) ----------------
    def machine_info(self) -> MachineInfo:
        """Firmware, settings and work offsets; the controller must be Idle (or in Alarm)."""
        return MachineInfo()

    def set_job_dir(self, path: Path | None) -> None:
        """The job's journal folder (a backend may keep its own resume records there)."""

    def report_extras(self) -> dict[str, Any]:
        """Backend figures for the run report (``alarms``, ``events`` and kind-specific counters)."""
        return {"alarms": [], "events": []}

    @property
    def reset_pending(self) -> bool:
        """A reset was sent and the controller is not yet back (send nothing meanwhile)."""
        return False

    def wake(self) -> None:
        """Called from another thread when an intent is queued: cut short a wait in :meth:`service`."""

    def busy(self) -> bool:
        """True while a job or command still needs service (the controller keeps polling)."""
        return False


__all__ = ["MachineBackend", "MachineInfo"]
