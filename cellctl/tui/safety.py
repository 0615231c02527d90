"""The terminal UI's safety rules as plain objects, testable without a screen.

* :class:`Interlock` — after an alarm or a lost link nothing moves until the operator re-arms.
* :func:`jog_delta` — a jog is one bounded increment (at most :data:`MAX_JOG_MM`) that stays inside
  the machine envelope.
* :class:`CutGate` — a real cut needs a passed dry run of the very same program (sha256).
* :func:`alarm_advice` — an alarm in words, with the action to take.

Lengths mm, feeds mm/min.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from cellctl.machine import MachineSnapshot
from cellctl.profile import Envelope

JOG_STEPS = (0.1, 1.0, 10.0)   # mm per key press
MAX_JOG_MM = max(JOG_STEPS)    # no single jog is longer than this on any axis

#: what the operator should do for a Grbl alarm code (the alarm's own text says what happened)
ALARM_ACTIONS: dict[int, str] = {
    1: "check the axis is clear of the limit switch, re-arm (a), then home (h): the position is lost",
    2: "re-arm (a) to unlock; the position is kept; fix the program or work offset before running again",
    3: "re-arm (a), then home (h): steps may have been lost",
    4: "check the probe wiring and its starting state, then re-arm (a)",
    5: "move the probe closer to the work or lengthen the probe travel, then re-arm (a)",
    6: "homing was reset: re-arm (a) and home (h) again",
    7: "close the safety door, re-arm (a) and home (h) again",
    8: "homing could not clear the switch: check wiring / pull-off ($27), re-arm (a) and home (h)",
    9: "homing found no switch: check the switch and $130-$132, re-arm (a) and home (h)",
    10: "a second limit triggered while homing: check the switches, re-arm (a) and home (h)",
}
DEFAULT_ACTION = "clear the cause at the machine, then re-arm (a); home (h) if the position may be lost"


def alarm_advice(snap: MachineSnapshot, grbl: bool = True) -> str:
    """One line: the alarm (or lost link) in words and what to do; "" when all is well.

    Read from the controller's live state (not the ended job's); ``grbl``: the alarm codes are
    Grbl's (their actions above), else the controller's own text with the general action.
    """
    if snap.link == "link lost":
        return "LINK LOST: nothing will move; check the cable / controller, then re-arm (a) to reconnect"
    if not snap.state.startswith("Alarm"):
        return ""
    if snap.last_alarm is None:
        return f"ALARM: the controller is locked -> {DEFAULT_ACTION}"
    code = snap.last_alarm.code
    action = ALARM_ACTIONS.get(code, DEFAULT_ACTION) if grbl else DEFAULT_ACTION
    return f"ALARM {code}: {snap.last_alarm.text} -> {action}"


@dataclass
class Interlock:
    """Latches on an alarm or a lost link; only :meth:`rearm` releases it.

    ``observe`` is fed every snapshot; ``why_locked`` is the reason a motion intent is refused. After
    a re-arm the condition that latched is ignored until a snapshot shows it cleared (the unlock or
    reconnect takes a moment); a new alarm or loss after that latches again.
    """

    locked: bool = False
    reason: str = ""
    _rearming: bool = field(default=False, repr=False)

    @staticmethod
    def _condition(snap: MachineSnapshot) -> str | None:
        if snap.link == "link lost":
            return "the link to the machine was lost"
        if snap.state.startswith("Alarm"):
            return f"alarm {snap.last_alarm.code}" if snap.last_alarm else "an alarm"
        return None

    def observe(self, snap: MachineSnapshot) -> None:
        why = self._condition(snap)
        if self._rearming:
            self._rearming = why is not None
            return
        if why is not None and not self.locked:
            self.locked, self.reason = True, why

    def rearm(self) -> None:
        self.locked, self.reason, self._rearming = False, "", True

    def why_locked(self, snap: MachineSnapshot | None = None) -> str | None:
        if self.locked:
            return f"locked after {self.reason}: nothing moves until you re-arm (a)"
        why = self._condition(snap) if snap is not None else None
        if why is not None:
            return f"the controller reports {why}: re-arm (a) first"
        return None


def jog_delta(step: float, direction: tuple[int, int, int], mpos: tuple[float, float, float] | None,
              envelope: Envelope) -> tuple[float, float, float]:
    """The (dx, dy, dz) mm of one jog key press; ValueError (in words) when it may not be sent.

    ``step`` is clamped to :data:`MAX_JOG_MM`; ``direction`` holds -1/0/+1 per axis.
    """
    if step <= 0 or step > MAX_JOG_MM:
        raise ValueError(f"jog step {step:g} mm is outside 0..{MAX_JOG_MM:g} mm")
    if mpos is None:
        raise ValueError("jog refused: the machine position is not known yet")
    d = tuple(float(s) * step for s in direction)
    target = tuple(p + q for p, q in zip(mpos, d))
    bad = envelope.violations(target)
    if bad:
        raise ValueError(f"jog refused: the target would leave the envelope ({', '.join(bad)})")
    return d  # type: ignore[return-value]


def file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass
class CutGate:
    """Remembers which programs passed a dry run; a real cut of any other program is refused."""

    passed: set[str] = field(default_factory=set)

    def record(self, sha256: str, ok: bool) -> None:
        if ok:
            self.passed.add(sha256)
        else:
            self.passed.discard(sha256)

    def why_not(self, sha256: str | None) -> str | None:
        """None when a real cut of the program with this hash may start, else the reason."""
        if sha256 is None:
            return "no program to cut yet (run the cam stage first)"
        if sha256 not in self.passed:
            return "a real cut needs a passed dry run of this same program first (d)"
        return None


__all__ = ["JOG_STEPS", "MAX_JOG_MM", "ALARM_ACTIONS", "alarm_advice", "Interlock", "jog_delta", "CutGate",
           "file_sha256"]
