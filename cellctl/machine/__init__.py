"""Machine control: the streamer, a controller thread a UI holds, and backends (GRBL)."""

from cellctl.machine.backend import MachineBackend
from cellctl.machine.controller import MachineController
from cellctl.machine.snapshot import (JOB_ALARM, JOB_ENDED, JOB_ERROR, JOB_FINISHED, JOB_HOLD, JOB_LINK_LOST,
                                      JOB_NONE, JOB_RUNNING, JOB_STOPPED, AlarmInfo, Job, JobError, JobObserver,
                                      MachineSnapshot)
from cellctl.machine.streamer import Ack, Streamer

__all__ = ["MachineBackend", "MachineController", "MachineSnapshot", "Job", "JobObserver", "JobError",
           "AlarmInfo", "Ack", "Streamer", "JOB_NONE", "JOB_RUNNING", "JOB_HOLD", "JOB_FINISHED", "JOB_ERROR",
           "JOB_ALARM", "JOB_LINK_LOST", "JOB_STOPPED", "JOB_ENDED"]
