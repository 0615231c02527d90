"""Grbl 1.1h's protocol and state machine in simulated time, without I/O.

Bytes go in through :meth:`GrblController.receive` (the receive interrupt: real-time
bytes acted on at once, the rest into the 128-byte ring); :meth:`step` advances
simulated time (motion, dwells, homing) and runs the main loop, which takes lines
from the ring only while the previous line has finished: a motion line is
answered ``ok`` once its last move is in the planner, so a full planner stops the
loop and throttles a character-counting sender, exactly as on the firmware.
Everything the controller sends accumulates in :attr:`out` (``\\r\\n`` line endings).
"""

from __future__ import annotations

import logging
from typing import Any

from cellctl.errors import ConfigError
from cellctl.gcode import Interpreter, firmware_line

from simulators.grbl import report, rx
from simulators.grbl.config import Faults, SimConfig
from simulators.grbl.execlog import ExecutedLog
from simulators.grbl.lines import LineRunner
from simulators.grbl.machine import Machine
from simulators.grbl.overrides import apply_overrides
from simulators.grbl.settings import GrblSettings

log = logging.getLogger(__name__)

ALARM_HARD_LIMIT, ALARM_SOFT_LIMIT, ALARM_ABORT_CYCLE = 1, 2, 3
ALARM_HOMING_FAIL_RESET = 6
#: report_alarm_message() waits this long (s) before anything else happens
ALARM_DELAY = 0.5
#: simulated-time slice for one pass of the main loop, s
MAX_SLICE = 0.01
#: bytes the ATmega328p UART holds while interrupts are off
UART_FIFO = 2


class GrblController:
    """The simulated controller. ``receive`` bytes, ``step`` time, read ``out``. One thread only."""

    def __init__(self, config: SimConfig, log_: ExecutedLog | None = None, faults: Faults | None = None) -> None:
        self.config = config
        self.faults = faults if faults is not None else config.faults
        self.settings = GrblSettings()
        # EEPROM content: order does not matter, so $20 (which needs $22) goes last
        for n, v in sorted(config.settings.items(), key=lambda kv: (int(kv[0]) == 20, int(kv[0]))):
            code = self.settings.store(int(n), float(v))
            if code:
                raise ConfigError(f"setting ${n}={v}: rejected by the firmware with error:{code}")
        self.settings.startup_lines = list(config.startup_lines)
        self.log = log_ if log_ is not None else ExecutedLog(None)
        self.machine = Machine(self.settings.kinematics(config.planner_blocks), self.log)
        self.interp = Interpreter()
        self.ring = rx.RxRing(config.rx_buffer)
        self.out = bytearray()
        self.now = 0.0
        self.state = "Alarm" if self.settings.homing else "Idle"
        self.phys_offset = tuple(config.power_on_position)  # physical = MPos + offset (until homed)
        self.counters = report.StatusCounters()
        self.f_ovr, self.r_ovr, self.s_ovr = 100, 100, 100
        self.spindle_stop_ovr = False
        self.build_info = ""
        self.runner = LineRunner(self)
        # real-time flags (sys_rt_exec_state and friends)
        self.rt: set[int] = set()
        self.hold_complete = False       # SUSPEND_HOLD_COMPLETE
        self.jog_cancel = False          # SUSPEND_JOG_CANCEL
        self.door_restore_until: float | None = None
        self.door_ajar = False
        self.locked = False              # critical event: only reset gets through
        self.soft_limit = False
        self.pending_soft_limit = False  # soft limit hit while moving: stopping, then ALARM:2
        self.reset_at: float | None = None  # reset in progress: re-init at this time
        self.homing_until: float | None = None
        self.homing_target: tuple[float, float, float] | None = None
        self.status_deferred = False
        self._last_pins = ""
        # the line being assembled (protocol_main_loop's line[] and flags)
        self._line: list[str] = []
        self._after_cr = False
        self.lines_received = 0
        self.bytes_received = 0
        self.busy_until = 0.0            # line_time: parser busy
        self.deaf_until = 0.0            # EEPROM write in progress: interrupts off
        self.deaf_kept = 0               # bytes the UART FIFO kept during the write
        self.eeprom_lost = 0             # bytes lost to EEPROM writes (for tests)
        self.tx_full = False             # set by the I/O edge: serial_write() would block
        # requests to the I/O edge
        self.close_requested = False
        self.stall_request: float | None = None
        self.stalled = False
        self._held_line: tuple[str, int] | None = None
        self.power_up()

    # ---------------------------------------------------------------- output
    def send(self, text: str) -> None:
        self.out += text.encode("ascii", "replace") + b"\r\n"

    def take_output(self) -> bytes:
        data = bytes(self.out)
        self.out.clear()
        return data

    # ---------------------------------------------------------------- reset / power-up
    def power_up(self) -> None:
        """Main.c's loop head: banner, alarm-lock message or startup lines."""
        self.out += b"\r\n" + report.BANNER.encode() + b"\r\n"
        if self.state in ("Alarm", "Sleep"):
            self.state = "Alarm"
            self.send(report.msg(report.MSG_ALARM_LOCK))
        else:
            self.state = "Idle"
            self.runner.run_startup_lines()

    def soft_reset(self) -> None:
        """``mc_reset()`` from 0x18 (or a fault, ``$C`` off, ``$RST``): stop dead, alarm if moving."""
        if self.reset_at is not None:
            return
        moving = self.state in ("Run", "Jog", "Home") or (self.state in ("Hold", "Door") and not self.hold_complete)
        alarm = None
        if self.state == "Home":
            alarm = ALARM_HOMING_FAIL_RESET
        elif moving and self.machine.moving():
            alarm = ALARM_ABORT_CYCLE
        self.machine.stop_dead()
        self.runner.abort()
        self.homing_until = None
        self.pending_soft_limit = False
        if alarm is not None:
            self.state = "Alarm"
            self.send(f"ALARM:{alarm}")
            self.reset_at = self.now + ALARM_DELAY
        else:
            self.reset_at = self.now

    def _finish_reset(self) -> None:
        self.reset_at = None
        self.locked = False
        self.soft_limit = False
        self.pending_soft_limit = False
        self.ring.clear()
        self._line.clear()
        self.rt.clear()
        self.hold_complete = self.jog_cancel = self.door_ajar = False
        self.door_restore_until = None
        self.spindle_stop_ovr = False
        self.f_ovr, self.r_ovr, self.s_ovr = 100, 100, 100
        self.machine.set_overrides(100, 100)
        self.counters = report.StatusCounters()
        self.interp.reset()
        self.interp.position = self.machine.position
        if self.runner.kin_dirty:
            self.machine.rebuild(self.settings.kinematics(self.config.planner_blocks))
            self.runner.kin_dirty = False
        if self.state not in ("Alarm", "Sleep"):
            self.state = "Idle"
        self.power_up()

    # ---------------------------------------------------------------- limit switches
    def pins(self) -> str:
        """Limit switches pressed (``Pn:`` letters): each axis has one at its homing end.

        The switch of an axis triggers beyond 0 (homing towards +) or beyond -max_travel ($23 bit
        set) in the physical frame, i.e. the machine frame homing establishes.
        """
        travel = self.settings.max_travel()
        mask = int(self.settings[23])
        out = ""
        for a, (p, o) in enumerate(zip(self.machine.position, self.phys_offset)):
            phys = p + o
            if (phys < -travel[a] - 1e-6) if mask & (1 << a) else (phys > 1e-6):
                out += "XYZ"[a]
        return out

    def _limit_switches(self) -> None:
        """Hard limits ($21): a switch that closes during motion stops everything, ALARM:1, locked."""
        pins = self.pins()
        new = set(pins) - set(self._last_pins)
        self._last_pins = pins
        if not new or not self.settings[21] or self.state == "Home" or self.locked:
            return
        self.machine.stop_dead()
        self.runner.abort()
        self.pending_soft_limit = False
        self.alarm(ALARM_HARD_LIMIT, critical=True)

    def alarm(self, code: int, critical: bool) -> None:
        """Raise ``ALARM:code``; a critical one (limits) locks until reset."""
        self.state = "Alarm"
        self.send(f"ALARM:{code}")
        if critical:
            self.send(report.msg(report.MSG_CRITICAL_EVENT))
            self.locked = True

    # ---------------------------------------------------------------- receive interrupt
    def receive(self, data: bytes) -> None:
        """Bytes from the wire, in order (the serial RX interrupt)."""
        f = self.faults
        for b in data:
            offset = self.bytes_received
            self.bytes_received += 1
            if self.now < self.deaf_until:   # interrupts off (EEPROM write): the UART keeps 2 bytes
                if self.deaf_kept >= UART_FIFO:
                    self.eeprom_lost += 1
                    continue
                self.deaf_kept += 1
            if f.drop_byte_at is not None and offset == f.drop_byte_at:
                f.drop_byte_at = None
                f.fired.append(f"drop_byte_at:{offset}")
                continue
            if f.garble_byte_at is not None and offset == f.garble_byte_at:
                f.garble_byte_at = None
                f.fired.append(f"garble_byte_at:{offset}")
                b ^= f.garble_mask
            kind = rx.classify(b)
            if kind == "realtime":
                if b == rx.CMD_RESET:
                    self.soft_reset()
                elif b == rx.CMD_JOG_CANCEL:
                    if self.state == "Jog":
                        self.rt.add(b)
                else:
                    self.rt.add(b)
            elif kind == "buffer":
                self.ring.put(b)

    # ---------------------------------------------------------------- time
    def step(self, dt: float) -> None:
        """Advance ``dt`` simulated seconds in slices of at most MAX_SLICE."""
        while dt > 1e-12:
            h = min(dt, MAX_SLICE)
            self._slice(h)
            dt -= h

    def _slice(self, dt: float) -> None:
        self.now += dt
        self.machine.advance(dt)
        self._limit_switches()
        if self.reset_at is not None:
            if self.now >= self.reset_at - 1e-12:
                self._finish_reset()
            return
        if self.stalled:
            return
        if self.locked:
            self.rt.discard(rx.CMD_STATUS_REPORT)
            return
        self._realtime()
        self._motion_events()
        if self.state in ("Hold", "Door", "Sleep"):
            self.runner.suspend_time(dt)
        if self.homing_until is not None:
            if self.now >= self.homing_until:
                self.runner.finish_homing()
            return
        self.runner.main_loop()
        self._realtime()

    # ---------------------------------------------------------------- protocol_exec_rt_system
    def _realtime(self) -> None:
        rt_ = self.rt
        if not rt_:
            return
        if rx.CMD_STATUS_REPORT in rt_:
            if self.state == "Home":
                self.status_deferred = True
            else:
                self.send(self.status_line())
            rt_.discard(rx.CMD_STATUS_REPORT)
        hold_cmds = {rx.CMD_FEED_HOLD, rx.CMD_JOG_CANCEL, rx.CMD_SAFETY_DOOR} & rt_
        if hold_cmds and self.state not in ("Alarm", "Check", "Home", "Sleep"):
            if self.state in ("Run", "Jog") and not self.jog_cancel:
                self.machine.hold()
                self.hold_complete = False
                if self.state == "Jog":
                    self.jog_cancel = True
            if self.state == "Idle":
                self.hold_complete = True
            if rx.CMD_SAFETY_DOOR in hold_cmds:
                self.send(report.msg(report.MSG_CHECK_DOOR))
                self.door_ajar = True    # SUSPEND_SAFETY_DOOR_AJAR: a jog being cancelled ends in Door
                if not self.jog_cancel:
                    self.door_restore_until = None
                    self.state = "Door"
            elif rx.CMD_FEED_HOLD in hold_cmds and self.state not in ("Door", "Jog"):
                self.state = "Hold"
        if rx.CMD_CYCLE_START in rt_ and not hold_cmds:
            self._cycle_start()
        rt_ -= {rx.CMD_FEED_HOLD, rx.CMD_JOG_CANCEL, rx.CMD_SAFETY_DOOR, rx.CMD_CYCLE_START}
        self._overrides(rt_)
        rt_.clear()

    def _cycle_start(self) -> None:
        if self.state == "Door":
            if self.hold_complete and self.door_restore_until is None:
                # SAFETY_DOOR_SPINDLE_DELAY / SAFETY_DOOR_COOLANT_DELAY while restoring (Door:3)
                delay = (4.0 if self.runner.spindle != "M5" else 0.0) + (1.0 if self.runner.coolant != "M9" else 0.0)
                self.door_restore_until = self.now + delay
            return
        if self.state == "Idle" or (self.state == "Hold" and self.hold_complete):
            self._resume_motion()

    def _resume_motion(self) -> None:
        self.spindle_stop_ovr = False
        self.door_ajar = False
        self.hold_complete = False
        self.door_restore_until = None
        if self.machine.moving():
            self.machine.resume()
            self.state = "Run"
        else:
            self.state = "Idle"

    def _overrides(self, cmds: set[int]) -> None:
        f, r, s = apply_overrides(cmds, self.f_ovr, self.r_ovr, self.s_ovr)
        if rx.CMD_SPINDLE_OVR_STOP in cmds and self.state == "Hold" and self.runner.spindle != "M5":
            self.spindle_stop_ovr = not self.spindle_stop_ovr   # stop, or restore on the second press
            self.counters.ovr = 0
        if cmds & {rx.CMD_COOLANT_FLOOD_OVR_TOGGLE, rx.CMD_COOLANT_MIST_OVR_TOGGLE} \
                and self.state in ("Idle", "Run", "Hold", "Jog"):
            for c, word in ((rx.CMD_COOLANT_MIST_OVR_TOGGLE, "M7"), (rx.CMD_COOLANT_FLOOD_OVR_TOGGLE, "M8")):
                if c in cmds:
                    self.runner.toggle_coolant(word)
            self.counters.ovr = 0
        if (f, r) != (self.f_ovr, self.r_ovr):
            self.f_ovr, self.r_ovr = f, r
            self.machine.set_overrides(f, r)
            self.counters.ovr = 0
        if s != self.s_ovr:
            self.s_ovr = s
            self.counters.ovr = 0

    # ---------------------------------------------------------------- cycle stop / hold complete
    def _motion_events(self) -> None:
        m = self.machine
        if self.pending_soft_limit:
            if m.held:
                self.pending_soft_limit = False
                m.stop_dead()
                self.alarm(ALARM_SOFT_LIMIT, critical=True)
            return
        if self.state in ("Hold", "Door") and not self.hold_complete and m.held:
            self.hold_complete = True
        if self.state == "Door" and self.door_restore_until is not None and self.now >= self.door_restore_until:
            self._resume_motion()
        if self.jog_cancel and m.held:
            m.stop_dead()
            self.interp.position = m.position
            self.jog_cancel = False
            self.hold_complete = self.door_ajar
            self.state = "Door" if self.door_ajar else "Idle"
            return
        if self.state in ("Run", "Jog") and not m.moving():
            self.state = "Idle"

    # ---------------------------------------------------------------- status
    def status_state(self) -> str:
        if self.state == "Hold":
            return "Hold:0" if self.hold_complete else "Hold:1"
        if self.state == "Door":
            if self.door_restore_until is not None:
                return "Door:3"
            return "Door:0" if self.hold_complete else "Door:2"
        return self.state

    def wco(self) -> tuple[float, float, float]:
        return self.interp.wco()

    def status_line(self) -> str:
        """``<...>`` exactly as report_realtime_status (advances the WCO/Ov counters)."""
        st = self.settings
        m = self.machine
        busy = self.state in ("Home", "Run", "Hold", "Jog", "Door")
        inputs = report.StatusInputs(
            state=self.status_state(), mpos=m.position, wco=self.wco(),
            report_mpos=st.report_mpos, report_buffer=st.report_buffer, inches=st.report_inches,
            planner_free=m.free(), rx_free=self.ring.available(), line_number=m.line_number(),
            feed_rate=m.speed, spindle_speed=self.runner.spindle_rpm(),
            overrides=(self.f_ovr, self.r_ovr, self.s_ovr),
            spindle=self.runner.spindle_flag(), coolant=self.runner.coolant_flags(), busy=busy,
            pins=self.pins(),
        )
        return report.status_report(inputs, self.counters)

    # ---------------------------------------------------------------- line assembly
    def next_line(self) -> tuple[str, bool, int] | None:
        """Take one complete line from the ring: (cleaned text, overflow, received-line count).

        None when the ring holds no complete line (the partial line stays assembled).
        """
        while True:
            c = self.ring.get()
            if c is None:
                return None
            ch = chr(c)
            if ch in "\r\n":
                counted = not (ch == "\n" and self._after_cr)
                self._after_cr = ch == "\r"
                raw = "".join(self._line)
                self._line.clear()
                if counted:
                    self.lines_received += 1
                text, overflow = firmware_line(raw)
                return text, overflow, (self.lines_received if counted else 0)
            self._after_cr = False
            self._line.append(ch)

    def time_critical(self) -> bool:
        """True while simulated time matters (motion, dwell, homing, a reset or line waiting)."""
        return (self.machine.moving() or bool(self.runner.steps) or self.reset_at is not None
                or self.homing_until is not None or self.door_restore_until is not None
                or self.now < self.busy_until or len(self.ring) > 0)

    def snapshot(self) -> dict[str, Any]:
        """A plain summary for tests and logs (called from the simulator thread)."""
        return {"state": self.status_state(), "mpos": self.machine.position, "wco": self.wco(),
                "lines_received": self.lines_received, "executed": self.log.count, "bytes_received": self.bytes_received,
                "rx_dropped": self.ring.dropped, "eeprom_lost": self.eeprom_lost, "planner_free": self.machine.free(),
                "starvations": getattr(self.machine.planner, "starvations", 0), "time": self.now}


__all__ = ["GrblController"]
