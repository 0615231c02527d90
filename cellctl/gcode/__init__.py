"""Pure G-code text and interpretation with Grbl 1.1h semantics (no I/O, no timing).

``clean_line`` / ``parse_words`` turn text into words; :class:`Interpreter` executes lines into
:class:`Block` records in machine coordinates (mm); :func:`arc_points` cuts arcs into chords as
Grbl's ``mc_arc`` does. Errors are :class:`cellctl.errors.GcodeError` with Grbl's ``code``.
"""

from cellctl.gcode.arcs import arc_length, arc_points, arc_radius, arc_segments, arc_sweep
from cellctl.gcode.codes import GRBL_ALARMS, GRBL_ERROR_NAMES, GRBL_ERRORS
from cellctl.gcode.interpreter import PLANE_AXES, WCS_NAMES, Interpreter
from cellctl.gcode.state import MM_PER_INCH, Block, ModalState
from cellctl.gcode.words import (LINE_BUFFER_SIZE, MAX_LINE_CHARS, clean_line, firmware_line, gcode_error,
                                 parse_words)

__all__ = [
    "clean_line", "firmware_line", "parse_words", "gcode_error", "LINE_BUFFER_SIZE", "MAX_LINE_CHARS",
    "GRBL_ERRORS", "GRBL_ALARMS", "GRBL_ERROR_NAMES",
    "Interpreter", "ModalState", "Block", "PLANE_AXES", "WCS_NAMES", "MM_PER_INCH",
    "arc_points", "arc_sweep", "arc_length", "arc_radius", "arc_segments",
]
