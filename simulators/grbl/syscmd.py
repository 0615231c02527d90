"""``$`` system commands of Grbl 1.1h (``system_execute_line``), with the firmware's state checks.

Returns the status code the main loop reports (0 = ``ok``), or None when the
command queued steps that report later (``$H``, ``$J=``).
"""

from __future__ import annotations

from cellctl.errors import GcodeError
from cellctl.gcode import WCS_NAMES

from simulators.grbl import report
from simulators.grbl.context import ControllerContext
from simulators.grbl.settings import read_float

STATUS_BAD_NUMBER_FORMAT = 2
STATUS_INVALID_STATEMENT = 3
STATUS_SETTING_DISABLED = 5
STATUS_IDLE_ERROR = 8
STATUS_LINE_LENGTH_EXCEEDED = 14
STATUS_TRAVEL_EXCEEDED = 15
EEPROM_LINE_SIZE = 80


def system_command(ctl: ControllerContext, line: str, count: int) -> int | None:  # noqa: C901
    """Execute one cleaned line starting with ``$``."""
    state = ctl.state
    c1 = line[1] if len(line) > 1 else ""
    rest = line[2:]
    if c1 == "":
        ctl.send(report.HELP)
        return 0
    if c1 == "J":
        if state not in ("Idle", "Jog"):
            return STATUS_IDLE_ERROR
        if not rest.startswith("="):
            return STATUS_INVALID_STATEMENT
        return _jog(ctl, line, count)
    if c1 in "$GCX":
        if rest:
            return STATUS_INVALID_STATEMENT
        if c1 == "$":
            if state in ("Run", "Hold"):
                return STATUS_IDLE_ERROR
            for text in ctl.settings.report():
                ctl.send(text)
        elif c1 == "G":
            ctl.send(ctl.interp.state.gc_report())
        elif c1 == "C":
            if state == "Check":
                ctl.send(report.msg(report.MSG_DISABLED))
                ctl.runner.steps.append(("respond", "ok", count))
                ctl.runner.steps.append(("reset",))
                return None
            if state != "Idle":
                return STATUS_IDLE_ERROR
            ctl.state = "Check"
            ctl.send(report.msg(report.MSG_ENABLED))
        elif c1 == "X":
            if state == "Alarm":
                ctl.send(report.msg(report.MSG_ALARM_UNLOCK))
                ctl.state = "Idle"
        return 0
    if state not in ("Idle", "Alarm"):
        return STATUS_IDLE_ERROR
    if c1 == "#":
        if rest:
            return STATUS_INVALID_STATEMENT
        it = ctl.interp
        for text in report.ngc_parameters({n: it.wcs[n] for n in WCS_NAMES}, it.g28, it.g30, it.g92,
                                          it.tlo, (0.0, 0.0, 0.0), False, ctl.settings.report_inches):
            ctl.send(text)
        return 0
    if c1 == "H":
        if not ctl.settings.homing:
            return STATUS_SETTING_DISABLED
        if rest:
            return STATUS_INVALID_STATEMENT
        ctl.runner.start_homing()
        return None
    if c1 == "S":
        if rest != "LP":
            return STATUS_INVALID_STATEMENT
        ctl.runner.steps.append(("respond", "ok", count))   # ok first, then the sleep takes effect
        ctl.runner.steps.append(("sleep",))
        return None
    if c1 == "I":
        if not rest:
            for text in report.build_info(ctl.build_info):
                ctl.send(text)
            return 0
        if not rest.startswith("="):
            return STATUS_INVALID_STATEMENT
        ctl.build_info = rest[1:]
        ctl.runner.eeprom_write(len(rest) + 1)
        return 0
    if c1 == "R":
        if len(rest) != 4 or not rest.startswith("ST=") or rest[3] not in "$#*":
            return STATUS_INVALID_STATEMENT
        what = rest[3]
        if what in "$*":
            ctl.settings.restore_defaults()
            ctl.runner.kin_dirty = True
        if what in "#*":
            for name in WCS_NAMES:
                ctl.interp.wcs[name] = (0.0, 0.0, 0.0)
            ctl.interp.g28 = ctl.interp.g30 = (0.0, 0.0, 0.0)
        if what == "*":
            ctl.settings.startup_lines = ["", ""]
            ctl.build_info = ""
        ctl.send(report.msg(report.MSG_RESTORE_DEFAULTS))
        ctl.runner.eeprom_write({"$": 100, "#": 104, "*": 1024}[what])
        ctl.runner.steps.append(("respond", "ok", count))
        ctl.runner.steps.append(("reset",))
        return None
    if c1 == "N":
        if not rest:
            for i, text in enumerate(ctl.settings.startup_lines):
                ctl.send(f"$N{i}={text}")
            return 0
        if state != "Idle":
            return STATUS_IDLE_ERROR
        return _store_startup(ctl, rest)
    return _store_setting(ctl, line)


def _store_setting(ctl: ControllerContext, line: str) -> int:
    got = read_float(line, 1)
    if got is None:
        return STATUS_BAD_NUMBER_FORMAT
    param, i = got
    if i >= len(line) or line[i] != "=":
        return STATUS_INVALID_STATEMENT
    got = read_float(line, i + 1)
    if got is None:
        return STATUS_BAD_NUMBER_FORMAT
    value, j = got
    if j != len(line) or param > 255:
        return STATUS_INVALID_STATEMENT
    old = ctl.settings.values.get(int(param))
    code = ctl.settings.store(int(param), value)
    if code == 0:
        n = int(param)
        ctl.runner.eeprom_write(5 if ctl.settings.values.get(n) != old else 1)
        if n in (11, 12) or 110 <= n <= 122:
            ctl.runner.kin_dirty = True
        if n in (10, 13):
            ctl.counters.wco = 0
    return code


def _store_startup(ctl: ControllerContext, rest: str) -> int:
    got = read_float(rest, 0)
    if got is None:
        return STATUS_BAD_NUMBER_FORMAT
    index, i = got
    if i >= len(rest) or rest[i] != "=":
        return STATUS_INVALID_STATEMENT
    block = rest[i + 1:]
    if len(block) + 1 > EEPROM_LINE_SIZE:
        return STATUS_LINE_LENGTH_EXCEEDED
    n = int(index)
    if n < 0 or n >= len(ctl.settings.startup_lines):
        return STATUS_INVALID_STATEMENT
    try:
        ctl.interp.copy().execute(block, 0)  # validated on a copy (the firmware executes it)
    except GcodeError as err:
        return err.code or 1
    ctl.settings.startup_lines[n] = block
    ctl.runner.eeprom_write(len(block) + 2)
    return 0


def _jog(ctl: ControllerContext, line: str, count: int) -> int | None:
    it = ctl.interp
    saved = it.position
    try:
        blocks = it.jog(line[3:], count)
    except GcodeError as err:
        return err.code or 1
    for b in blocks:
        if ctl.settings.soft_limits and not ctl.settings.within_travel(b.end):
            it.position = saved
            return STATUS_TRAVEL_EXCEEDED
    n_word = ctl.runner._n_word(line[3:])
    for b in blocks:
        ctl.runner.steps.append(("block", b, n_word))
    ctl.runner.steps.append(("respond", "ok", count))
    return None
