"""Grbl 1.1h response codes: ``error:N`` and ``ALARM:N`` texts.

Taken from Grbl 1.1h ``doc/markdown/interface.md`` and ``doc/csv/error_codes_en_US.csv``
(``grbl/report.h`` names in comments). Code 17 and 38 are the 1.1h additions (laser mode
needs PWM; tool number over 255).
"""

from __future__ import annotations

#: Grbl 1.1h ``error:N`` code -> description
GRBL_ERRORS: dict[int, str] = {
    1: "G-code words consist of a letter and a value. Letter was not found.",  # EXPECTED_COMMAND_LETTER
    2: "Numeric value format is not valid or missing an expected value.",  # BAD_NUMBER_FORMAT
    3: "Grbl '$' system command was not recognized or supported.",  # INVALID_STATEMENT
    4: "Negative value received for an expected positive value.",  # NEGATIVE_VALUE
    5: "Homing cycle is not enabled via settings.",  # SETTING_DISABLED
    6: "Minimum step pulse time must be greater than 3usec.",  # SETTING_STEP_PULSE_MIN
    7: "EEPROM read failed. Reset and restored to default values.",  # SETTING_READ_FAIL
    8: "Grbl '$' command cannot be used unless Grbl is IDLE. Ensures smooth operation during a job.",  # IDLE_ERROR
    9: "G-code locked out during alarm or jog state.",  # SYSTEM_GC_LOCK
    10: "Soft limits cannot be enabled without homing also enabled.",  # SOFT_LIMIT_ERROR
    11: "Max characters per line exceeded. Line was not processed and executed.",  # OVERFLOW
    12: "Grbl '$' setting value exceeds the maximum step rate supported.",  # MAX_STEP_RATE_EXCEEDED
    13: "Safety door detected as opened and door state initiated.",  # CHECK_DOOR
    14: "Build info or startup line exceeded EEPROM line length limit.",  # LINE_LENGTH_EXCEEDED
    15: "Jog target exceeds machine travel. Command ignored.",  # TRAVEL_EXCEEDED
    16: "Jog command with no '=' or contains prohibited g-code.",  # INVALID_JOG_COMMAND
    17: "Laser mode requires PWM output.",  # SETTING_DISABLED_LASER
    20: "Unsupported or invalid g-code command found in block.",  # GCODE_UNSUPPORTED_COMMAND
    21: "More than one g-code command from same modal group found in block.",  # GCODE_MODAL_GROUP_VIOLATION
    22: "Feed rate has not yet been set or is undefined.",  # GCODE_UNDEFINED_FEED_RATE
    23: "G-code command in block requires an integer value.",  # GCODE_COMMAND_VALUE_NOT_INTEGER
    24: "Two G-code commands that both require the use of the XYZ axis words were detected in the block.",
    25: "A G-code word was repeated in the block.",  # GCODE_WORD_REPEATED
    26: "A G-code command implicitly or explicitly requires XYZ axis words in the block, but none were detected.",
    27: "N line number value is not within the valid range of 1 - 9,999,999.",  # GCODE_INVALID_LINE_NUMBER
    28: "A G-code command was sent, but is missing some required P or L value words in the line.",
    29: "Grbl supports six work coordinate systems G54-G59. G59.1, G59.2, and G59.3 are not supported.",
    30: "The G53 G-code command requires either a G0 seek or G1 feed motion mode to be active. "
        "A different motion was active.",
    31: "There are unused axis words in the block and G80 motion mode cancel is active.",
    32: "A G2 or G3 arc was commanded but there are no XYZ axis words in the selected plane to trace the arc.",
    33: "The motion command has an invalid target. G2, G3, and G38.2 generates this error, if the arc is "
        "impossible to generate or if the probe target is the current position.",
    34: "A G2 or G3 arc, traced with the radius definition, had a mathematical error when computing the arc "
        "geometry. Try either breaking up the arc into semi-circles or quadrants, or redefine them with the "
        "arc offset definition.",
    35: "A G2 or G3 arc, traced with the offset definition, is missing the IJK offset word in the selected "
        "plane to trace the arc.",
    36: "There are unused, leftover G-code words that aren't used by any command in the block.",
    37: "The G43.1 dynamic tool length offset command cannot apply an offset to an axis other than its "
        "configured axis. The Grbl default axis is the Z-axis.",
    38: "Tool number greater than max supported value.",  # GCODE_MAX_VALUE_EXCEEDED
}

#: Grbl 1.1h ``ALARM:N`` code -> description
GRBL_ALARMS: dict[int, str] = {
    1: "Hard limit triggered. Machine position is likely lost due to sudden and immediate halt. "
       "Re-homing is highly recommended.",
    2: "G-code motion target exceeds machine travel. Machine position safely retained. Alarm may be unlocked.",
    3: "Reset while in motion. Grbl cannot guarantee position. Lost steps are likely. "
       "Re-homing is highly recommended.",
    4: "Probe fail. The probe is not in the expected initial state before starting probe cycle, where G38.2 "
       "and G38.3 is not triggered and G38.4 and G38.5 is triggered.",
    5: "Probe fail. Probe did not contact the workpiece within the programmed travel for G38.2 and G38.4.",
    6: "Homing fail. Reset during active homing cycle.",
    7: "Homing fail. Safety door was opened during active homing cycle.",
    8: "Homing fail. Cycle failed to clear limit switch when pulling off. "
       "Try increasing pull-off setting or check wiring.",
    9: "Homing fail. Could not find limit switch within search distance. Defined as 1.5 * max_travel on "
       "search and 5 * pulloff on locate phases.",
}

#: short names (Grbl 1.0 style messages from the csv) for one-line operator output
GRBL_ERROR_NAMES: dict[int, str] = {
    1: "Expected command letter", 2: "Bad number format", 3: "Invalid statement", 4: "Value < 0",
    5: "Setting disabled", 6: "Value < 3 usec", 7: "EEPROM read fail. Using defaults", 8: "Not idle",
    9: "G-code lock", 10: "Homing not enabled", 11: "Line overflow", 12: "Step rate > 30kHz",
    13: "Check Door", 14: "Line length exceeded", 15: "Travel exceeded", 16: "Invalid jog command",
    17: "Setting disabled", 20: "Unsupported command", 21: "Modal group violation", 22: "Undefined feed rate",
    23: "Command value not integer", 24: "Axis command conflict", 25: "Word repeated", 26: "No axis words",
    27: "Invalid line number", 28: "Value word missing", 29: "Unsupported coordinate system",
    30: "G53 invalid motion mode", 31: "Axis words exist", 32: "No axis words in plane", 33: "Invalid target",
    34: "Arc radius error", 35: "No offsets in plane", 36: "Unused words", 37: "G43 dynamic axis error",
    38: "Max value exceeded",
}

__all__ = ["GRBL_ERRORS", "GRBL_ALARMS", "GRBL_ERROR_NAMES"]
