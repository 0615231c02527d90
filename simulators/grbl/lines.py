"""The main loop's line execution: G-code lines turned into planner moves, dwells, syncs, pauses.

Grbl's ``gc_execute_line`` blocks inside ``mc_line`` while the planner is full,
inside ``protocol_buffer_synchronize`` for G4 / M0 / M2 / spindle and coolant
changes, and in the suspend loop during a hold. Here the same line is a queue
of *steps*; the main loop runs steps until one has to wait, and reads no new
line until the queue is empty. The line's ``ok`` / ``error:N`` is the last step.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace
from collections.abc import Callable
from typing import Any

from cellctl.errors import GcodeError
from cellctl.gcode import Block

from simulators.grbl import report
from simulators.grbl.context import ControllerContext
from simulators.grbl.execlog import make_record
from simulators.grbl.homing import homing_plan
from simulators.grbl.syscmd import system_command

STATUS_GC_LOCK = 9
STATUS_OVERFLOW = 11
STATUS_TRAVEL_EXCEEDED = 15


class LineRunner:
    """Executes received lines for the controller (a :class:`ControllerContext`, which owns state and machine)."""

    def __init__(self, ctl: ControllerContext) -> None:
        self.ctl = ctl
        self.steps: deque[tuple[Any, ...]] = deque()
        self.kin_dirty = False
        self.spindle = "M5"   # spindle state actually applied (after the sync)
        self.speed = 0.0
        self.coolant = "M9"

    # ------------------------------------------------------------------ spindle / coolant
    def spindle_on(self) -> bool:
        """Is the spindle turning (M3/M4, not stopped by 0x9E or an open door)?"""
        ctl = self.ctl
        door_off = ctl.state == "Door" and ctl.hold_complete and ctl.door_restore_until is None
        return self.spindle != "M5" and not ctl.spindle_stop_ovr and not door_off

    def coolant_on(self) -> bool:
        ctl = self.ctl
        door_off = ctl.state == "Door" and ctl.hold_complete and ctl.door_restore_until is None
        return self.coolant != "M9" and not door_off

    def spindle_flag(self) -> str:
        if not self.spindle_on():
            return ""
        return "S" if self.spindle == "M3" else "C"

    def coolant_flags(self) -> str:
        if not self.coolant_on():
            return ""
        return ("F" if "M8" in self.coolant else "") + ("M" if "M7" in self.coolant else "")

    def spindle_rpm(self) -> float:
        """``sys.spindle_speed``: programmed S scaled by the override, clamped to $30/$31 (rpm)."""
        if not self.spindle_on():
            return 0.0
        st = self.ctl.settings
        rpm = self.speed * 0.01 * self.ctl.s_ovr
        rpm_max, rpm_min = st[30], st[31]
        if rpm_min >= rpm_max or rpm >= rpm_max:
            return rpm_max
        if rpm <= rpm_min:
            return 0.0 if rpm == 0.0 else rpm_min
        return rpm

    def toggle_coolant(self, word: str) -> None:
        words = set(self.coolant.split()) - {"M9"}
        words ^= {word}
        text = " ".join(sorted(words)) or "M9"
        self.coolant = text
        self.ctl.interp.state = replace(self.ctl.interp.state, coolant=text)

    # ------------------------------------------------------------------ main loop
    def abort(self) -> None:
        """A reset: drop the line in progress (it gets no response)."""
        self.steps.clear()
        self.ctl._held_line = None
        self.spindle, self.speed, self.coolant = "M5", 0.0, "M9"

    def suspend_time(self, dt: float) -> None:
        """A dwell does not count down while the controller is suspended (hold, door, sleep)."""
        if self.steps and self.steps[0][0] == "dwelling":
            self.steps[0][2][0] += dt

    def main_loop(self) -> None:
        """Run pending steps, then take new lines while nothing waits; auto cycle start."""
        ctl = self.ctl
        while True:
            if not self._run_steps():
                break
            if ctl.state in ("Hold", "Door", "Sleep") or ctl.homing_until is not None:
                break  # the suspend loop: no lines are read
            if ctl.reset_at is not None or ctl.locked or ctl.close_requested or ctl.stalled \
                    or ctl.stall_request is not None:
                break
            if ctl.now < ctl.busy_until or ctl.tx_full:
                break
            if ctl._held_line is not None:
                text, count = ctl._held_line
                ctl._held_line = None
                self.execute_line(text, False, count)
                continue
            got = ctl.next_line()
            if got is None:
                break
            text, overflow, count = got
            if self._line_faults(text, count):
                continue
            self.execute_line(text, overflow, count)
            if ctl.config.line_time > 0:
                ctl.busy_until = ctl.now + ctl.config.line_time
        if ctl.state == "Idle" and ctl.machine.moving() and ctl.reset_at is None:
            ctl._resume_motion()  # protocol_auto_cycle_start

    def _line_faults(self, text: str, count: int) -> bool:
        """Faults keyed to the received-line count; True when the line was consumed by one."""
        ctl, f = self.ctl, self.ctl.faults
        if count <= 0:
            return False
        if f.stall is not None and f.stall[0] == count:
            ctl.stall_request = f.stall[1]
            f.fired.append(f"stall:{count}")
            f.stall = None
            ctl._held_line = (text, count)
            return True
        if f.reset_at_line is not None and f.reset_at_line == count:
            f.reset_at_line = None
            f.fired.append(f"reset_at_line:{count}")
            ctl.soft_reset()
            return True
        if f.error_at_line is not None and f.error_at_line[0] == count:
            code = f.error_at_line[1]
            f.error_at_line = None
            f.fired.append(f"error_at_line:{count}")
            self.steps.append(("respond", f"error:{code}", count))
            self._run_steps()
            return True
        return False

    def execute_line(self, text: str, overflow: bool, count: int) -> None:
        ctl = self.ctl
        if overflow:
            status: int | None = STATUS_OVERFLOW
        elif not text:
            status = 0
        elif text[0] == "$":
            status = system_command(ctl, text, count)
        elif ctl.state in ("Alarm", "Jog"):
            status = STATUS_GC_LOCK
        else:
            status = self.gcode(text, count)
        if status is not None:
            self.steps.append(("respond", "ok" if status == 0 else f"error:{status}", count))
        self._run_steps()

    # ------------------------------------------------------------------ G-code
    def gcode(self, text: str, count: int) -> int | None:
        """Parse one G-code line into steps; a status code now, or None when steps were queued."""
        ctl = self.ctl
        before = ctl.interp.state
        wco_before = ctl.interp.wco()
        stored_before = (dict(ctl.interp.wcs), ctl.interp.g28, ctl.interp.g30)
        try:
            blocks = ctl.interp.execute(text, count)
        except GcodeError as err:
            return err.code or 1
        after = ctl.interp.state
        if ctl.interp.wco() != wco_before:
            ctl.counters.wco = 0
        n_word = self._n_word(text)
        spindle_change = after.spindle != before.spindle or (after.speed != before.speed and after.spindle != "M5")
        if spindle_change:
            if not ctl.settings.laser_mode:
                self.steps.append(("sync",))
            self.steps.append(("spindle", after.spindle, after.speed))
        if after.coolant != before.coolant:
            self.steps.append(("sync",))
            self.steps.append(("coolant", after.coolant))
        for b in blocks:
            self._queue_block(b, n_word)
        if (dict(ctl.interp.wcs), ctl.interp.g28, ctl.interp.g30) != stored_before:
            self.eeprom_write(13)   # G10 L2/L20, G28.1, G30.1: three floats and a checksum
        self.steps.append(("respond", "ok", count))
        return None

    def eeprom_write(self, nbytes: int) -> None:
        """Queue an EEPROM write of ``nbytes`` (no-op unless ``eeprom_byte_time`` is set)."""
        t = self.ctl.config.eeprom_byte_time
        if t > 0 and nbytes > 0:
            self.steps.append(("eeprom", nbytes * t))

    @staticmethod
    def _n_word(text: str) -> int:
        if not text.startswith("N"):
            return 0
        digits = ""
        for c in text[1:]:
            if not c.isdigit():
                break
            digits += c
        return int(digits) if digits else 0

    def _queue_block(self, b: Block, n_word: int) -> None:
        if b.kind in ("rapid", "line", "arc", "jog"):
            self.steps.append(("block", b, n_word))
        elif b.kind == "dwell":
            self.steps.append(("sync",))
            self.steps.append(("dwell", b))
        elif b.kind == "pause":
            self.steps.append(("sync",))
            self.steps.append(("pause",))
        elif b.kind == "end":
            self.steps.append(("sync",))
            self.steps.append(("end",))

    # ------------------------------------------------------------------ steps
    def _run_steps(self) -> bool:
        """Run queued steps; True when the queue is empty (the line has finished)."""
        ctl = self.ctl
        while self.steps:
            if ctl.reset_at is not None or ctl.locked:
                return False
            step = self.steps[0]
            if not self._handlers[step[0]](self, step, ctl.state == "Check"):
                return False
        return True

    # Each handler gets the head step and whether the controller is in check mode; it returns
    # True when the step is done (and removed, or replaced by its continuation), False to wait.
    def _respond(self, step: tuple[Any, ...], check: bool) -> bool:
        ctl, f = self.ctl, self.ctl.faults
        self.steps.popleft()
        _, text, count = step
        if f.swallow_ok_at_line is not None and f.swallow_ok_at_line == count and text == "ok":
            f.swallow_ok_at_line = None
            f.fired.append(f"swallow_ok_at_line:{count}")
        else:
            ctl.send(text)
        if f.close_after_lines is not None and count >= f.close_after_lines:
            f.close_after_lines = None
            f.fired.append(f"close_after_lines:{count}")
            ctl.close_requested = True
        return True

    def _block(self, step: tuple[Any, ...], check: bool) -> bool:
        """``mc_line`` / ``mc_arc``: soft-limit check of every chord, then queue the moves."""
        ctl, m = self.ctl, self.ctl.machine
        _, b, n_word = step
        if check and not ctl.settings.soft_limits:
            self.steps.popleft()   # nothing to check, nothing to move
            return True
        moves = m.moves_for(b)
        if ctl.settings.soft_limits and b.kind != "jog":
            if any(not ctl.settings.within_travel(mv.end) for mv in moves):
                self._soft_limit()
                return False
        self.steps.popleft()
        if check:
            return True
        self.steps.appendleft(("moves", b, deque(moves)))
        m.start_block(b, n_word, len(moves))
        if b.kind == "jog" and ctl.state == "Idle":
            ctl.state = "Jog"
        return True

    def _moves(self, step: tuple[Any, ...], check: bool) -> bool:
        """Push moves while the planner has room; a full planner stops the main loop."""
        ctl, m = self.ctl, self.ctl.machine
        pending: deque[Any] = step[2]
        while pending and m.free() > 0:
            m.push(pending.popleft())
        if pending:
            if ctl.state == "Idle":
                ctl._resume_motion()  # auto cycle start: the planner is full
            return False
        self.steps.popleft()
        return True

    def _sync(self, step: tuple[Any, ...], check: bool) -> bool:
        """``protocol_buffer_synchronize``: wait until every queued move has run."""
        ctl = self.ctl
        if not check and (ctl.machine.moving() or ctl.state in ("Run", "Hold", "Door")):
            if ctl.state == "Idle":
                ctl._resume_motion()
            return False
        self.steps.popleft()
        return True

    def _spindle(self, step: tuple[Any, ...], check: bool) -> bool:
        self.steps.popleft()
        if not check:
            self.spindle, self.speed = step[1], step[2]
            self.ctl.counters.ovr = 0
        return True

    def _coolant(self, step: tuple[Any, ...], check: bool) -> bool:
        self.steps.popleft()
        if not check:
            self.coolant = step[1]
            self.ctl.counters.ovr = 0
        return True

    def _dwell(self, step: tuple[Any, ...], check: bool) -> bool:
        self.steps.popleft()
        if not check:
            b = step[1]
            self.steps.appendleft(("dwelling", b, [self.ctl.now + b.dwell]))
        return True

    def _dwelling(self, step: tuple[Any, ...], check: bool) -> bool:
        ctl = self.ctl
        if ctl.now < step[2][0] - 1e-12:
            return False
        self.steps.popleft()
        b = step[1]
        pos = ctl.machine.position
        ctl.log.append(make_record(b.line, pos, pos, "G4", 0.0, b.wco, dwell=b.dwell))
        return True

    def _pause(self, step: tuple[Any, ...], check: bool) -> bool:
        """M0: a feed hold from Idle (Hold:0); the line's ok waits for cycle start."""
        self.steps.popleft()
        if not check:
            self.ctl.state = "Hold"
            self.ctl.hold_complete = True
            self.steps.appendleft(("paused",))
        return True

    def _paused(self, step: tuple[Any, ...], check: bool) -> bool:
        if self.ctl.state in ("Hold", "Door"):
            return False
        self.steps.popleft()
        return True

    def _end(self, step: tuple[Any, ...], check: bool) -> bool:
        """M2/M30 after the sync: spindle and coolant off, WCO refresh, ``[MSG:Pgm End]``."""
        self.steps.popleft()
        if not check:
            self.spindle, self.coolant = "M5", "M9"
            self.ctl.counters.wco = 0   # system_flag_wco_change()
        self.ctl.send(report.msg(report.MSG_PROGRAM_END))
        return True

    def _eeprom(self, step: tuple[Any, ...], check: bool) -> bool:
        """An EEPROM write: the main loop waits and the receive interrupt is off meanwhile."""
        ctl = self.ctl
        self.steps.popleft()
        ctl.deaf_until = ctl.now + step[1]
        ctl.deaf_kept = 0
        self.steps.appendleft(("eeprom_wait",))
        return True

    def _eeprom_wait(self, step: tuple[Any, ...], check: bool) -> bool:
        if self.ctl.now < self.ctl.deaf_until:
            return False
        self.steps.popleft()
        return True

    def _sleep(self, step: tuple[Any, ...], check: bool) -> bool:
        ctl = self.ctl
        self.steps.popleft()
        ctl.machine.stop_dead()
        self.spindle, self.coolant = "M5", "M9"
        ctl.send(report.msg(report.MSG_SLEEP))
        ctl.state = "Sleep"
        return False

    def _reset(self, step: tuple[Any, ...], check: bool) -> bool:
        self.steps.popleft()
        self.ctl.soft_reset()
        return False

    def _homing(self, step: tuple[Any, ...], check: bool) -> bool:
        self.steps.popleft()
        self._start_homing()
        return False

    _handlers: dict[str, Callable[[LineRunner, tuple[Any, ...], bool], bool]] = {
        "respond": _respond, "block": _block, "moves": _moves, "sync": _sync, "spindle": _spindle,
        "coolant": _coolant, "dwell": _dwell, "dwelling": _dwelling, "pause": _pause, "paused": _paused,
        "end": _end, "sleep": _sleep, "reset": _reset, "homing": _homing, "eeprom": _eeprom,
        "eeprom_wait": _eeprom_wait,
    }

    def _soft_limit(self) -> None:
        """``limits_soft_check``: controlled stop if moving, then ALARM:2 and the critical lock.

        The offending line gets no response; everything queued is discarded.
        """
        ctl = self.ctl
        self.steps.clear()
        ctl.soft_limit = True
        if ctl.machine.moving() and ctl.state == "Run":
            ctl.machine.hold()
            ctl.state = "Hold"
            ctl.hold_complete = False
            ctl.pending_soft_limit = True
            return
        ctl.machine.stop_dead()
        ctl.alarm(2, critical=True)

    # ------------------------------------------------------------------ homing
    def start_homing(self) -> None:
        self.steps.append(("homing",))

    def _start_homing(self) -> None:
        ctl = self.ctl
        ctl.state = "Home"
        phys = tuple(p + o for p, o in zip(ctl.machine.position, ctl.phys_offset))
        duration, final = homing_plan(ctl.settings, phys)  # type: ignore[arg-type]
        ctl.homing_until = ctl.now + duration
        ctl.homing_target = final

    def finish_homing(self) -> None:
        ctl = self.ctl
        final = ctl.homing_target or (0.0, 0.0, 0.0)
        ctl.homing_until = None
        ctl.homing_target = None
        ctl.machine.rebuild(ctl.settings.kinematics(ctl.config.planner_blocks), final)
        ctl.phys_offset = (0.0, 0.0, 0.0)
        ctl.interp.position = final
        if ctl.status_deferred:
            ctl.send(ctl.status_line())
            ctl.status_deferred = False
        ctl.state = "Idle"
        self.run_startup_lines()
        ctl.send("ok")

    def run_startup_lines(self) -> None:
        """``system_execute_startup``: each stored $N line runs and reports ``>line:ok``."""
        ctl = self.ctl
        for text in ctl.settings.startup_lines:
            if not text:
                continue
            try:
                blocks = ctl.interp.execute(text, 0)
                status = "ok"
            except GcodeError as err:
                blocks, status = [], f"error:{err.code or 1}"
            ctl.send(f">{text}:{status}")
            for b in blocks:
                self._queue_block(b, 0)
