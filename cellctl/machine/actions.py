"""Operator actions on a machine of either kind -- unlock, home, reset, jog, zero -- that hold on real
firmware timing.

On a real Grbl 1.1h motion takes real time: ``$J=`` is answered ``ok`` as soon as the jog is planned,
and G-code (``G10``) and ``$`` commands sent while it moves are refused (``error:9``, G-code lock).
So every action first brings the controller to a state that accepts it:

- Run, Jog, Home (motion that ends by itself): wait until it is Idle again, up to ``timeout`` s, then
  :class:`DeviceTimeout` naming the state -- nothing was sent;
- Hold, Door, Sleep, Check (wait for the operator), Alarm (unless the action clears it): refuse at once
  with the reason and what to do.

A jog returns only once the motion has ended: a status report *requested after* the controller
accepted the jog shows Idle (``MachineSnapshot.status_count`` tells a fresh report from a stale one);
the returned snapshot holds the final position. Positions mm, feeds mm/min, times s.
"""

from __future__ import annotations

from concurrent.futures import Future
from typing import Any

from cellctl.errors import ConfigError, ControllerAlarm, DeviceError, DeviceTimeout, EnvelopeError, GcodeError
from cellctl.gcode import GRBL_ERRORS
from cellctl.machine.controller import MachineController
from cellctl.machine.snapshot import MachineSnapshot
from cellctl.profile import Envelope

#: controller states (the part before ':') that end by themselves
MOVING = ("Run", "Jog", "Home")
#: states each action may be sent in
ACCEPTS = {"unlock": ("Idle", "Alarm"), "home": ("Idle", "Alarm"), "jog": ("Idle",), "zero": ("Idle",)}
#: s for a controller to answer a command that is not motion
ANSWER_S = 10.0


def base_state(snap: MachineSnapshot) -> str:
    """``"Hold:0"`` -> ``"Hold"``."""
    return snap.state.split(":")[0]


def ready_for(ctl: MachineController, action: str, timeout: float) -> MachineSnapshot:
    """Wait until the controller accepts ``action`` (see the module text); the snapshot it is in then."""
    url = ctl.backend.url
    snap = _fresh(ctl)
    if base_state(snap) in MOVING:
        try:
            snap = ctl.wait(lambda s: base_state(s) not in MOVING or s.link != "connected", timeout)
        except DeviceTimeout:
            raise DeviceTimeout(f"{url}: {action}: the controller is still {ctl.snapshot().state} after "
                                f"{timeout:g} s; nothing was sent (raise --timeout, or stop it)") from None
    state = base_state(snap)
    if snap.link != "connected":
        raise DeviceError(f"{url}: {action}: link {snap.link}")
    if state in ACCEPTS[action]:
        return snap
    if state == "Alarm":
        what = f" (ALARM:{snap.last_alarm.code} {snap.last_alarm.text})" if snap.last_alarm else ""
        raise ControllerAlarm(f"{url}: {action} refused: the controller is in Alarm{what}; "
                              "`cellctl machine unlock` or `cellctl machine home` first",
                              code=snap.last_alarm.code if snap.last_alarm else None)
    if state == "Hold":
        raise DeviceError(f"{url}: {action} refused: the controller is in feed hold ({snap.state}); resume the job "
                          "or `cellctl machine reset` first")
    raise DeviceError(f"{url}: {action} refused: the controller is {snap.state}, not Idle")


def _fresh(ctl: MachineController) -> MachineSnapshot:
    """A snapshot from a status report requested after this call (a motion command sent just before
    may not show in the last one); the latest one when the controller stays silent (homing)."""
    seen = ctl.snapshot().status_count
    try:
        return ctl.wait(lambda s: s.status_count >= seen + 2 and s.state != "Unknown", ANSWER_S / 5)
    except DeviceTimeout:
        return ctl.wait(lambda s: s.state != "Unknown", ANSWER_S)


def _answer(ctl: MachineController, what: str, submitted: Future[Any], timeout: float) -> Any:
    """The backend's result; a GRBL command's answer (``ok`` / ``error:N``) when it returned a future."""
    url = ctl.backend.url
    result = submitted.result(ANSWER_S)
    if isinstance(result, Future):
        try:
            result = result.result(timeout)
        except TimeoutError:
            raise DeviceTimeout(f"{url}: no answer to {what} within {timeout:g} s") from None
    kind = getattr(getattr(result, "kind", None), "name", None)
    if kind == "ERROR":
        code = getattr(result, "code", None)
        text = GRBL_ERRORS.get(code, "") if code is not None else getattr(result, "text", "")
        raise GcodeError(f"{url}: {what} refused: error:{code} {text}" if code is not None
                         else f"{url}: {what} failed: {text}", code=code)
    return result


def _settled(ctl: MachineController, after: int, timeout: float, what: str) -> MachineSnapshot:
    """The first snapshot from a status report newer than ``after`` (plus one, in flight) showing the
    machine no longer moving."""
    try:
        return ctl.wait(lambda s: s.status_count >= after + 2 and (base_state(s) not in MOVING
                                                                  or s.link != "connected"), timeout)
    except DeviceTimeout:
        raise DeviceTimeout(f"{ctl.backend.url}: {what}: still {ctl.snapshot().state} after {timeout:g} s") from None


def _raise_alarm(ctl: MachineController, snap: MachineSnapshot, what: str) -> None:
    if base_state(snap) == "Alarm" and snap.last_alarm is not None:
        raise ControllerAlarm(f"{ctl.backend.url}: {what}: ALARM:{snap.last_alarm.code} {snap.last_alarm.text}",
                              code=snap.last_alarm.code)


def unlock(ctl: MachineController, timeout: float = 120.0) -> MachineSnapshot:
    """Clear an alarm lock (GRBL ``$X``; Modbus: the reset-alarm command)."""
    ready_for(ctl, "unlock", timeout)
    _answer(ctl, "unlock", ctl.unlock(), timeout)
    return _settled(ctl, ctl.snapshot().status_count, ANSWER_S, "unlock")


def home(ctl: MachineController, timeout: float = 120.0) -> MachineSnapshot:
    """Run the homing cycle (GRBL ``$H``: answered once homing has ended)."""
    ready_for(ctl, "home", timeout)
    _answer(ctl, "home", ctl.home(), timeout)
    snap = _settled(ctl, ctl.snapshot().status_count, timeout, "home")
    _raise_alarm(ctl, snap, "home")
    return snap


def jog(ctl: MachineController, dx: float, dy: float, dz: float, feed: float, timeout: float = 120.0,
        envelope: Envelope | None = None) -> MachineSnapshot:
    """Move by (dx, dy, dz) mm at ``feed`` mm/min; returns once the machine is Idle again, with the final
    position. A target outside ``envelope`` (machine mm) is refused before anything is sent."""
    if not (dx or dy or dz):
        raise ConfigError("jog: give a distance with -x, -y or -z (mm)")
    if feed <= 0:
        raise ConfigError(f"jog: feed must be positive (mm/min), got {feed:g}")
    snap = ready_for(ctl, "jog", timeout)
    if envelope is not None and snap.mpos is not None:
        target = tuple(p + d for p, d in zip(snap.mpos, (dx, dy, dz)))
        if not envelope.contains(target):
            where = ", ".join(envelope.violations(target))
            raise EnvelopeError(f"{ctl.backend.url}: jog refused: the target leaves the travel envelope ({where}, "
                                "machine mm)")
    _answer(ctl, "jog", ctl.jog(dx, dy, dz, feed), ANSWER_S)
    snap = _settled(ctl, ctl.snapshot().status_count, timeout, "jog")
    _raise_alarm(ctl, snap, "jog")
    return snap


def zero(ctl: MachineController, axes: str = "XYZ", timeout: float = 120.0) -> MachineSnapshot:
    """Make the current position the G54 work zero of ``axes`` (GRBL ``G10 L20 P1``; Modbus: the
    profile's ``[work] origin``)."""
    axes = axes.upper()
    if not axes or any(a not in "XYZ" for a in axes):
        raise ConfigError(f"zero: axes must be letters of XYZ, got {axes!r}")
    ready_for(ctl, "zero", timeout)
    _answer(ctl, "zero", ctl.zero(axes), ANSWER_S)
    return _settled(ctl, ctl.snapshot().status_count, ANSWER_S, "zero")


def reset(ctl: MachineController, timeout: float = 10.0) -> MachineSnapshot:
    """Soft reset (GRBL ``^X``: stops at once, drops what is buffered; Modbus: stop and reset the alarm)."""
    ctl.reset().result(ANSWER_S)
    ctl.wait(lambda s: not ctl.backend.reset_pending, timeout)
    return _settled(ctl, ctl.snapshot().status_count, timeout, "reset")


__all__ = ["ready_for", "unlock", "home", "jog", "zero", "reset", "base_state", "MOVING", "ACCEPTS"]
