"""Grbl 1.1h ``$`` settings: factory defaults, validation on store, ``$$`` report.

Mirrors ``settings.c`` / ``report.c`` of gnea/grbl 1.1h with ``defaults.h``
DEFAULTS_GENERIC. Lengths mm, rates mm/min, accelerations mm/s^2, times ms/us as
the firmware states them. Pure: values in, status codes and text out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from cellctl.gcode.words import read_float
from cellctl.profile import Kinematics

__all__ = ["GrblSettings", "DEFAULTS", "read_float"]

#: status codes used by the settings module (report.h)
STATUS_OK = 0
STATUS_BAD_NUMBER_FORMAT = 2
STATUS_INVALID_STATEMENT = 3
STATUS_NEGATIVE_VALUE = 4
STATUS_SETTING_STEP_PULSE_MIN = 6
STATUS_SOFT_LIMIT_ERROR = 10

#: Grbl 1.1h factory defaults (defaults.h, DEFAULTS_GENERIC), in $$ order
DEFAULTS: dict[int, float] = {
    0: 10, 1: 25, 2: 0, 3: 0, 4: 0, 5: 0, 6: 0, 10: 1, 11: 0.010, 12: 0.002, 13: 0,
    20: 0, 21: 0, 22: 0, 23: 0, 24: 25.0, 25: 500.0, 26: 250, 27: 1.0, 30: 1000.0, 31: 0.0, 32: 0,
    100: 250.0, 101: 250.0, 102: 250.0, 110: 500.0, 111: 500.0, 112: 500.0,
    120: 10.0, 121: 10.0, 122: 10.0, 130: 200.0, 131: 200.0, 132: 200.0,
}
#: settings printed as integers (uint8 in the firmware); the rest print with 3 decimals
INTEGER = {0, 1, 2, 3, 4, 5, 6, 10, 13, 20, 21, 22, 23, 26, 32}
BOOLEAN = {4, 5, 6, 13, 20, 21, 22, 32}
#: printed with 0 decimals (N_DECIMAL_RPMVALUE)
RPM = {30, 31}


def _fmt(n: int, value: float) -> str:
    if n in INTEGER:
        return str(int(value))
    if n in RPM:
        return f"{value:.0f}"
    return f"{value:.3f}"


@dataclass
class GrblSettings:
    """The controller's EEPROM: global settings, startup lines ($N0, $N1)."""

    values: dict[int, float] = field(default_factory=lambda: dict(DEFAULTS))
    startup_lines: list[str] = field(default_factory=lambda: ["", ""])

    def __getitem__(self, n: int) -> float:
        return self.values[n]

    def store(self, n: int, value: float) -> int:
        """``$n=value`` as ``settings_store_global_setting``: 0 or a Grbl error code."""
        if value < 0.0:
            return STATUS_NEGATIVE_VALUE
        if n >= 100:
            axis_group, axis = divmod(n - 100, 10)
            if axis_group > 3 or axis > 2:
                return STATUS_INVALID_STATEMENT
            self.values[n] = float(value)
            return STATUS_OK
        if n not in DEFAULTS:
            return STATUS_INVALID_STATEMENT
        int_value = int(math.trunc(value)) % 256  # uint8_t int_value = trunc(value)
        if n == 0 and int_value < 3:
            return STATUS_SETTING_STEP_PULSE_MIN
        if n == 20 and int_value and not self.values[22]:
            return STATUS_SOFT_LIMIT_ERROR
        if n in BOOLEAN:
            self.values[n] = 1 if int_value else 0
            if n == 22 and not int_value:
                self.values[20] = 0  # disabling homing forces soft limits off
        elif n in INTEGER:
            self.values[n] = int_value
        else:
            self.values[n] = float(value)
        return STATUS_OK

    def restore_defaults(self) -> None:
        """``$RST=$``: factory settings (startup lines kept, as in the firmware)."""
        self.values = dict(DEFAULTS)

    def report(self) -> list[str]:
        """The ``$$`` lines, e.g. ``$11=0.010`` (without line endings)."""
        return [f"${n}={_fmt(n, v)}" for n, v in sorted(self.values.items())]

    # -- derived quantities ---------------------------------------------------------------------
    @property
    def report_mpos(self) -> bool:
        """$10 bit 0: report MPos (True) or WPos (False)."""
        return bool(int(self.values[10]) & 1)

    @property
    def report_buffer(self) -> bool:
        """$10 bit 1: add the Bf: field."""
        return bool(int(self.values[10]) & 2)

    @property
    def report_inches(self) -> bool:
        return bool(self.values[13])

    @property
    def soft_limits(self) -> bool:
        return bool(self.values[20])

    @property
    def homing(self) -> bool:
        return bool(self.values[22])

    @property
    def laser_mode(self) -> bool:
        return bool(self.values[32])

    def max_travel(self) -> tuple[float, float, float]:
        """$130-$132, mm (positive; the envelope is [-travel, 0] in machine coordinates)."""
        return (self.values[130], self.values[131], self.values[132])

    def within_travel(self, target: tuple[float, float, float] | list[float], tol: float = 1e-6) -> bool:
        """``system_check_travel_limits`` negated: is a machine target (mm) inside [-max_travel, 0]?"""
        return all(-t - tol <= p <= tol for p, t in zip(target, self.max_travel()))

    def kinematics(self, planner_blocks: int = 15) -> Kinematics:
        """The planner's limits from $11, $12, $110-$112 (mm/min), $120-$122 (mm/s^2)."""
        v = self.values
        return Kinematics(
            max_rate=(v[110], v[111], v[112]),
            acceleration=(v[120], v[121], v[122]),
            junction_deviation=v[11],
            arc_tolerance=v[12],
            planner_blocks=planner_blocks,
        )
