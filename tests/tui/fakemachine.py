"""A recording stand-in for MachineController for the key-map and snapshot tests (fixed snapshot)."""

from __future__ import annotations

from concurrent.futures import Future
from typing import Any

from cellctl.machine import AlarmInfo, MachineSnapshot

SNAPSHOT = MachineSnapshot(link="connected", state="Run", job="running", mpos=(-50.0, -60.0, -5.0),
                           wpos=(150.0, 140.0, 5.0), planner_free=9, rx_free=40, window_used=88, line=7,
                           lines_total=19, lines_sent=12, lines_acked=7, progress=7 / 19, eta_s=31.0, feed=1200.0,
                           spindle=0.0, overrides=(100, 100, 100), message="streaming program.nc", version="1.1h",
                           elapsed_s=12.0)
ALARMED = MachineSnapshot(link="connected", state="Alarm", job="alarm", mpos=(-50.0, -60.0, -5.0),
                          wpos=(150.0, 140.0, 5.0), last_alarm=AlarmInfo(1, "Hard limit triggered."),
                          version="1.1h")


class FakeBackend:
    url = "fake://machine"


class RecordingController:
    """Records every intent as (name, args); ``snap`` is what snapshot() returns."""

    def __init__(self, snap: MachineSnapshot = SNAPSHOT) -> None:
        self.snap = snap
        self.calls: list[tuple[str, tuple[Any, ...]]] = []
        self.backend = FakeBackend()

    def _rec(self, name: str, *args: Any) -> Future[Any]:
        self.calls.append((name, args))
        f: Future[Any] = Future()
        f.set_result(None)
        return f

    def open(self) -> MachineSnapshot:
        return self.snap

    def close(self) -> None:
        self.calls.append(("close", ()))

    def snapshot(self) -> MachineSnapshot:
        return self.snap

    def __getattr__(self, name: str) -> Any:
        if name in ("start", "hold", "resume", "stop", "reset", "jog", "jog_cancel", "override", "unlock", "home",
                    "rearm"):
            return lambda *a: self._rec(name, *a)
        raise AttributeError(name)

    def names(self) -> list[str]:
        return [c[0] for c in self.calls]
