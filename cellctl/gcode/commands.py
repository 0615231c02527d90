"""Step 2 of Grbl 1.1h ``gc_execute_line``: import the words of one block.

Command words (G, M) are sorted into their modal groups with Grbl's checks in Grbl's order
(``error:20`` unsupported, ``21`` modal group violation, ``23`` not an integer, ``24`` two axis
commands); value words are recorded with ``25`` (repeated), ``4`` (negative F/N/P/S/T) and
``38`` (T over 255). Nothing here changes the interpreter.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from cellctl.errors import GcodeError
from cellctl.gcode.state import ModalState

MAX_TOOL_NUMBER = 255
AX_NONE, AX_NON_MODAL, AX_MOTION, AX_TLO = 0, 1, 2, 3
_VALUE_LETTERS = frozenset("FIJKLNPRSTXYZ")
_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}


def _split(value: float) -> tuple[int, int]:
    """Grbl's integer part and 100x mantissa of a command value (``G91.1`` -> (91, 10))."""
    iv = int(value)
    return iv, int(round(100.0 * (value - iv)))


@dataclass
class Scan:
    """The block's commands and values after step 2 (modes as they will be if the block is accepted)."""

    motion: str
    plane: str
    units: str
    distance: str
    feed_mode: str
    wcs: str
    spindle: str
    coolant: set[str]
    non_modal: str | None = None      # G4 G10 G28 G28.1 G30 G30.1 G53 G92 G92.1
    axis_command: int = AX_NONE
    tlo_mode: str | None = None       # G43.1 | G49
    flow: str | None = None           # M0 M2 M30
    groups: set[str] = field(default_factory=set)
    values: dict[str, float] = field(default_factory=dict)
    xyz: dict[int, float] = field(default_factory=dict)
    ijk: dict[int, float] = field(default_factory=dict)


def scan_words(words: list[tuple[str, float]], st: ModalState, jog: bool,
               fail: Callable[..., GcodeError]) -> Scan:  # noqa: C901
    """Import the words of one block into a :class:`Scan`; raise ``fail(code, detail)`` like Grbl."""
    motion = "G1" if jog else st.motion
    plane, units, distance = st.plane, st.units, st.distance
    feed_mode = "G94" if jog else st.feed_mode
    wcs, spindle = st.wcs, st.spindle
    coolant = set(st.coolant.split()) - {"M9"}
    non_modal: str | None = None
    axis_command = AX_NONE
    tlo_mode: str | None = None
    flow: str | None = None
    groups: set[str] = set()
    values: dict[str, float] = {}
    xyz: dict[int, float] = {}
    ijk: dict[int, float] = {}

    for letter, value in words:
        if letter == "G":
            if value < 0 or value >= 256:
                raise fail(20, f"G{value:g}")
            iv, mant = _split(value)
            if iv in (10, 28, 30, 92, 4, 53):
                if iv in (10, 28, 30, 92) and mant == 0:
                    if axis_command:
                        raise fail(24, f"G{iv} with another axis command")
                    axis_command = AX_NON_MODAL
                group = "G0"
                non_modal = f"G{iv}"
                if iv in (28, 30, 92):
                    if mant not in (0, 10):
                        raise fail(20, f"G{value:g}")
                    if mant == 10:
                        non_modal = f"G{iv}.1"
                    mant = 0
            elif iv in (0, 1, 2, 3, 38):
                if axis_command:
                    raise fail(24, f"G{iv} with another axis command")
                axis_command = AX_MOTION
                group = "G1"
                if iv == 38:
                    raise fail(20, f"G{value:g} probing is not supported by this controller model")
                motion = f"G{iv}"
            elif iv == 80:
                group, motion = "G1", "G80"
            elif iv in (17, 18, 19):
                group, plane = "G2", f"G{iv}"
            elif iv in (90, 91):
                if mant == 0:
                    group, distance = "G3", f"G{iv}"
                else:
                    group = "G4"
                    if mant != 10 or iv == 90:
                        raise fail(20, f"G{value:g} (only G91.1 arc IJK mode)")
                    mant = 0
            elif iv in (93, 94):
                group, feed_mode = "G5", f"G{iv}"
            elif iv in (20, 21):
                group, units = "G6", f"G{iv}"
            elif iv == 40:
                group = "G7"
            elif iv in (43, 49):
                group = "G8"
                if axis_command:
                    raise fail(24, f"G{value:g} with another axis command")
                axis_command = AX_TLO
                if iv == 49:
                    tlo_mode = "G49"
                elif mant == 10:
                    tlo_mode = "G43.1"
                else:
                    raise fail(20, f"G{value:g} (only G43.1 and G49)")
                mant = 0
            elif 54 <= iv <= 59:
                group, wcs = "G12", f"G{iv}"
            elif iv == 61:
                group = "G13"
                if mant != 0:
                    raise fail(20, f"G{value:g}")
            else:
                raise fail(20, f"G{value:g}")
            if mant > 0:
                raise fail(23, f"G{value:g}")
            if group in groups:
                raise fail(21, f"G{value:g}")
            groups.add(group)
        elif letter == "M":
            if value < 0:
                raise fail(23, f"M{value:g}")
            iv, mant = _split(value)
            if mant > 0:
                raise fail(23, f"M{value:g}")
            if iv in (0, 1, 2, 30):
                group = "M4"
                flow = None if iv == 1 else f"M{iv}"  # M1 optional stop: ignored, as Grbl
            elif iv in (3, 4, 5):
                group, spindle = "M7", f"M{iv}"
            elif iv in (7, 8, 9):
                group = "M8"
                if iv == 9:
                    coolant = set()
                else:
                    coolant.add(f"M{iv}")
            else:
                raise fail(20, f"M{value:g}")
            if group in groups:
                raise fail(21, f"M{value:g}")
            groups.add(group)
        else:
            if letter not in _VALUE_LETTERS:
                raise fail(20, f"{letter} words are not supported")
            if letter == "T" and value > MAX_TOOL_NUMBER:
                raise fail(38, f"T{value:g} > {MAX_TOOL_NUMBER}")
            if letter in values:
                raise fail(25, f"{letter} twice")
            if letter in "FNPTS" and value < 0:
                raise fail(4, f"{letter}{value:g}")
            values[letter] = value
            if letter in _AXIS_INDEX:
                xyz[_AXIS_INDEX[letter]] = value
            elif letter in "IJK":
                ijk["IJK".index(letter)] = value

    return Scan(motion, plane, units, distance, feed_mode, wcs, spindle, coolant, non_modal, axis_command,
                tlo_mode, flow, groups, values, xyz, ijk)


__all__ = ["Scan", "scan_words", "AX_NONE", "AX_NON_MODAL", "AX_MOTION", "AX_TLO", "MAX_TOOL_NUMBER"]
