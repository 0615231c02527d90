"""What a UI sees of a machine: a frozen :class:`MachineSnapshot`, and the :class:`Job` it runs.

Positions mm, feeds mm/min, times s. Snapshots are immutable values, safe to hand across threads.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Protocol

from drivers.grbl.program import ProgramLine

Vec3 = tuple[float, float, float]

#: job states
JOB_NONE, JOB_RUNNING, JOB_HOLD, JOB_FINISHED, JOB_ERROR, JOB_ALARM, JOB_LINK_LOST, JOB_STOPPED = (
    "none", "running", "hold", "finished", "error", "alarm", "link lost", "stopped")
JOB_ENDED = (JOB_FINISHED, JOB_ERROR, JOB_ALARM, JOB_LINK_LOST, JOB_STOPPED)


@dataclass(frozen=True)
class JobError:
    """An ``error:N`` the controller gave for a program line (``line`` is the source line)."""

    line: int
    code: int
    text: str


@dataclass(frozen=True)
class AlarmInfo:
    code: int
    text: str


@dataclass(frozen=True)
class MachineSnapshot:
    """One consistent view of the machine and its job."""

    link: str = "closed"                 # "connected" | "link lost" | "closed"
    state: str = "Unknown"               # controller state, e.g. "Idle", "Run", "Hold:0", "Alarm"
    job: str = JOB_NONE                  # job state (JOB_* above)
    mpos: Vec3 | None = None             # machine position, mm
    wpos: Vec3 | None = None             # work position, mm
    planner_free: int | None = None      # planner blocks free (Bf), when reported
    rx_free: int | None = None           # RX bytes free (Bf), when reported
    window_used: int = 0                 # bytes the sender has in flight (character counting)
    line: int = 0                        # source line of the last acknowledged program line
    lines_total: int = 0
    lines_sent: int = 0
    lines_acked: int = 0
    bytes_sent: int = 0
    progress: float = 0.0                # 0..1 (acknowledged / total)
    eta_s: float | None = None           # remaining time estimate, s
    feed: float | None = None            # current feed, mm/min
    spindle: float | None = None
    overrides: tuple[int, int, int] = (100, 100, 100)
    last_alarm: AlarmInfo | None = None
    errors: tuple[JobError, ...] = ()
    message: str = ""                    # the last event, in words
    version: str = ""                    # controller firmware, e.g. "1.1h"
    elapsed_s: float = 0.0               # job time so far, s
    status_count: int = 0                # status reports received so far (one later than an event = fresh)


class JobObserver(Protocol):
    """Receives the job's events (the journal is one). Called on the controller's thread."""

    def on_sent(self, line: ProgramLine) -> None: ...     # before the bytes go out (write-ahead)
    def on_ack(self, line: ProgramLine, ok: bool, code: int | None) -> None: ...
    def on_position(self, line: int, mpos: Vec3, state: str) -> None: ...
    def on_end(self, job_state: str, message: str) -> None: ...
    def flush(self) -> None: ...                          # optional: before a burst of lines is written


@dataclass
class Job:
    """A program to stream. ``lines`` is lazy (an iterator over the file); ``total`` counts program lines."""

    lines: Iterable[ProgramLine]
    total: int
    name: str = "program"
    check: bool = False                   # run in $C check mode, collecting every error
    observer: JobObserver | None = None
    time_marks: list[tuple[int, float]] = field(default_factory=list)  # (source line, estimated s from start)
    estimate_s: float | None = None       # estimated total run time, s


__all__ = ["MachineSnapshot", "Job", "JobObserver", "JobError", "AlarmInfo", "JOB_NONE", "JOB_RUNNING",
           "JOB_HOLD", "JOB_FINISHED", "JOB_ERROR", "JOB_ALARM", "JOB_LINK_LOST", "JOB_STOPPED", "JOB_ENDED"]
