"""Text the Grbl 1.1h firmware sends, formatted as ``report.c`` does.

Every message ends in ``\\r\\n`` on the wire; the functions here return the text
without the line ending. Positions are mm with 3 decimals (inches, 4 decimals,
when ``$13=1``); rates mm/min with 0 decimals (inch/min, 1 decimal).
"""

from __future__ import annotations

from dataclasses import dataclass

VERSION = "1.1h"
BUILD = "20190830"
BANNER = f"Grbl {VERSION} ['$' for help]"
INCH_PER_MM = 0.0393701

MSG_CRITICAL_EVENT = "Reset to continue"
MSG_ALARM_LOCK = "'$H'|'$X' to unlock"
MSG_ALARM_UNLOCK = "Caution: Unlocked"
MSG_ENABLED = "Enabled"
MSG_DISABLED = "Disabled"
MSG_CHECK_DOOR = "Check Door"
MSG_PROGRAM_END = "Pgm End"
MSG_RESTORE_DEFAULTS = "Restoring defaults"
MSG_SLEEP = "Sleeping"

#: how many status reports pass between WCO / Ov fields (config.h REPORT_*_REFRESH_*_COUNT)
WCO_REFRESH_BUSY, WCO_REFRESH_IDLE = 30, 10
OVR_REFRESH_BUSY, OVR_REFRESH_IDLE = 20, 10

HELP = "[HLP:$$ $# $G $I $N $x=val $Nx=line $J=line $SLP $C $X $H ~ ! ? ctrl-x]"


def msg(text: str) -> str:
    """A feedback message, ``[MSG:text]``."""
    return f"[MSG:{text}]"


def coord(value_mm: float, inches: bool = False) -> str:
    """``printFloat_CoordValue``: mm with 3 decimals, or inches with 4."""
    if inches:
        return f"{value_mm * INCH_PER_MM:.4f}"
    return f"{value_mm:.3f}"


def axes(values: tuple[float, float, float] | list[float], inches: bool = False) -> str:
    """``report_util_axis_values``: ``x,y,z``."""
    return ",".join(coord(v, inches) for v in values)


def rate(value_mm_min: float, inches: bool = False) -> str:
    """``printFloat_RateValue``: mm/min with 0 decimals, or inch/min with 1."""
    if inches:
        return f"{value_mm_min * INCH_PER_MM:.1f}"
    return f"{int(value_mm_min + 0.5) if value_mm_min >= 0 else -int(-value_mm_min + 0.5)}"


def build_info(user_info: str = "") -> list[str]:
    """``$I``: version line and compile options (variable spindle, 15 blocks, 128 bytes RX)."""
    return [f"[VER:{VERSION}.{BUILD}:{user_info}]", "[OPT:V,15,128]"]


def ngc_parameters(wcs: dict[str, tuple[float, float, float]], g28: tuple[float, float, float],
                   g30: tuple[float, float, float], g92: tuple[float, float, float],
                   tlo: float, probe: tuple[float, float, float], probe_ok: bool,
                   inches: bool = False) -> list[str]:
    """``$#``: G54-G59, G28, G30, G92, TLO and PRB, machine mm."""
    out = [f"[{name}:{axes(wcs.get(name, (0.0, 0.0, 0.0)), inches)}]"
           for name in ("G54", "G55", "G56", "G57", "G58", "G59")]
    out.append(f"[G28:{axes(g28, inches)}]")
    out.append(f"[G30:{axes(g30, inches)}]")
    out.append(f"[G92:{axes(g92, inches)}]")
    out.append(f"[TLO:{coord(tlo, inches)}]")
    out.append(f"[PRB:{axes(probe, inches)}:{1 if probe_ok else 0}]")
    return out


@dataclass
class StatusCounters:
    """``sys.report_wco_counter`` / ``sys.report_ovr_counter``: zero means 'include it next time'."""

    wco: int = 0
    ovr: int = 0


@dataclass(frozen=True)
class StatusInputs:
    """Everything a status report shows. Positions machine mm, rates mm/min."""

    state: str                                  # "Idle", "Run", "Hold:0", ...
    mpos: tuple[float, float, float]
    wco: tuple[float, float, float]
    report_mpos: bool = True                    # $10 bit 0
    report_buffer: bool = False                 # $10 bit 1
    inches: bool = False                        # $13
    planner_free: int = 15
    rx_free: int = 128
    line_number: int = 0                        # N word of the executing block, 0 if none
    feed_rate: float = 0.0                      # actual, mm/min
    spindle_speed: float = 0.0                  # rpm
    pins: str = ""                              # e.g. "XYZ", "P", "D"
    overrides: tuple[int, int, int] = (100, 100, 100)
    spindle: str = ""                           # "S" (CW), "C" (CCW) or ""
    coolant: str = ""                           # "F", "M", "FM" or ""
    busy: bool = False                          # state is homing/cycle/hold/jog/door


def status_report(s: StatusInputs, counters: StatusCounters) -> str:
    """``report_realtime_status``: ``<Idle|MPos:0.000,0.000,0.000|FS:0,0|WCO:0.000,0.000,0.000>``.

    Updates ``counters`` exactly as the firmware does, so WCO and Ov appear intermittently.
    """
    parts = [s.state]
    if s.report_mpos:
        parts.append("MPos:" + axes(s.mpos, s.inches))
    else:
        parts.append("WPos:" + axes(tuple(m - w for m, w in zip(s.mpos, s.wco)), s.inches))
    if s.report_buffer:
        parts.append(f"Bf:{s.planner_free},{s.rx_free}")
    if s.line_number > 0:
        parts.append(f"Ln:{s.line_number}")
    parts.append(f"FS:{rate(s.feed_rate, s.inches)},{s.spindle_speed:.0f}")
    if s.pins:
        parts.append("Pn:" + s.pins)
    if counters.wco > 0:
        counters.wco -= 1
    else:
        counters.wco = (WCO_REFRESH_BUSY if s.busy else WCO_REFRESH_IDLE) - 1
        if counters.ovr == 0:
            counters.ovr = 1  # overrides on the next report
        parts.append("WCO:" + axes(s.wco, s.inches))
    if counters.ovr > 0:
        counters.ovr -= 1
    else:
        counters.ovr = (OVR_REFRESH_BUSY if s.busy else OVR_REFRESH_IDLE) - 1
        parts.append("Ov:{},{},{}".format(*s.overrides))
        if s.spindle or s.coolant:
            parts.append("A:" + s.spindle + s.coolant)
    return "<" + "|".join(parts) + ">"
