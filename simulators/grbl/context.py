"""What the line runner (:mod:`simulators.grbl.lines`) and the ``$`` commands
(:mod:`simulators.grbl.syscmd`) need of the controller that owns them, as protocols.

:class:`simulators.grbl.controller.GrblController` provides it; the two modules type against these
protocols instead of importing the controller, so imports run one way: controller -> lines ->
syscmd -> context. Times s (simulated), positions mm.
"""

from __future__ import annotations

from collections import deque
from typing import Any, Protocol

from cellctl.gcode import Interpreter

from simulators.grbl.config import Faults, SimConfig
from simulators.grbl.execlog import ExecutedLog
from simulators.grbl.machine import Machine
from simulators.grbl.report import StatusCounters
from simulators.grbl.settings import GrblSettings

Vec3 = tuple[float, float, float]


class RunnerContext(Protocol):
    """The part of the line runner the ``$`` commands drive."""

    steps: deque[tuple[Any, ...]]
    kin_dirty: bool

    def eeprom_write(self, nbytes: int) -> None: ...
    def start_homing(self) -> None: ...
    @staticmethod
    def _n_word(text: str) -> int: ...


class ControllerContext(Protocol):
    """The controller's state and services as the line runner and the ``$`` commands use them."""

    config: SimConfig
    faults: Faults
    settings: GrblSettings
    log: ExecutedLog
    machine: Machine
    interp: Interpreter
    counters: StatusCounters
    runner: RunnerContext
    now: float
    state: str
    build_info: str
    s_ovr: int
    spindle_stop_ovr: bool
    phys_offset: Vec3
    hold_complete: bool
    door_restore_until: float | None
    locked: bool
    soft_limit: bool
    pending_soft_limit: bool
    reset_at: float | None
    homing_until: float | None
    homing_target: Vec3 | None
    status_deferred: bool
    busy_until: float
    deaf_until: float
    deaf_kept: int
    tx_full: bool
    close_requested: bool
    stall_request: float | None
    stalled: bool
    _held_line: tuple[str, int] | None

    def send(self, text: str) -> None: ...
    def soft_reset(self) -> None: ...
    def alarm(self, code: int, critical: bool) -> None: ...
    def status_line(self) -> str: ...
    def next_line(self) -> tuple[str, bool, int] | None: ...
    def _resume_motion(self) -> None: ...


__all__ = ["ControllerContext", "RunnerContext"]
