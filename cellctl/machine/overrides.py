"""Override stepping: reach a feed/rapid/spindle override target one real-time byte at a time.

Grbl keeps override requests as flags (``sys_rt_exec_motion_override``): the same byte twice
before its main loop runs counts once. So the steps (100 % reset, +-10, +-1) are sent one at a
time, ``spacing_s`` apart, and re-aimed from the ``Ov:`` values that status reports give back.
Pure: times are passed in (s), bytes come out.
"""

from __future__ import annotations

from drivers.grbl.responses import RT, override_bytes

KINDS = {"feed": 0, "rapid": 1, "spindle": 2}


def apply_override(kind: str, current: int, byte: int) -> int:
    """The override value (%) after one real-time byte (realtime_cmds.md), clamped to 10..200 %."""
    if kind == "rapid":
        return {RT.RAPID_100[0]: 100, RT.RAPID_50[0]: 50, RT.RAPID_25[0]: 25}[byte]
    base = RT.FEED_100[0] if kind == "feed" else RT.SPINDLE_100[0]
    delta = {0: None, 1: 10, 2: -10, 3: 1, 4: -1}[byte - base]
    return 100 if delta is None else max(10, min(200, current + delta))


class OverrideStepper:
    """Targets in, one byte at a time out; ``sync`` with reported ``Ov:`` values."""

    def __init__(self, spacing_s: float = 0.03, settle_s: float = 0.15) -> None:
        self.spacing_s = spacing_s      # s between bytes
        self.settle_s = settle_s        # s after the last byte before a report is trusted
        self.targets: dict[str, int] = {}
        self.expect = [100, 100, 100]
        self._sent_t = float("-inf")

    def aim(self, kind: str, percent: int) -> None:
        """Set a target; :class:`ValueError` for an unknown kind or a value Grbl cannot take."""
        if kind not in KINDS:
            raise ValueError(f"unknown override {kind!r}: feed, rapid or spindle")
        override_bytes(kind, 100, percent)   # validates the range
        self.targets[kind] = percent

    def next_byte(self, now: float) -> bytes | None:
        """The byte to send now (then call again later), or ``None``."""
        if not self.targets or now - self._sent_t < self.spacing_s:
            return None
        for kind, target in self.targets.items():
            idx = KINDS[kind]
            current = self.expect[idx]
            if current == target:
                continue
            step = override_bytes(kind, current, target)[:1]
            self.expect[idx] = apply_override(kind, current, step[0])
            self._sent_t = now
            return step
        return None

    def sync(self, reported: tuple[int, int, int], now: float) -> None:
        """Re-aim from a status report's ``Ov:`` once no byte is in transit; drop targets reached."""
        if now - self._sent_t < self.settle_s:
            return
        self.expect = list(reported)
        for kind in [k for k, t in self.targets.items() if self.expect[KINDS[k]] == t]:
            del self.targets[kind]


__all__ = ["OverrideStepper", "apply_override", "KINDS"]
