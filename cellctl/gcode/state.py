"""The parser's modal state and the executable blocks it produces (plain frozen dataclasses)."""

from __future__ import annotations

from dataclasses import dataclass

Vec3 = tuple[float, float, float]

MM_PER_INCH = 25.4
#: (axis_0, axis_1, axis_linear) per plane, as Grbl: G18 is the ZX plane
PLANE_AXES: dict[str, tuple[int, int, int]] = {"G17": (0, 1, 2), "G18": (2, 0, 1), "G19": (1, 2, 0)}


def fmt_num(value: float, decimals: int = 4) -> str:
    """A number as short G-code text: ``400``, ``12.5``, ``-0.0254`` (at most ``decimals`` places)."""
    text = f"{value:.{decimals}f}".rstrip("0").rstrip(".")
    return "0" if text in ("", "-0") else text


def _grbl_int(value: float) -> int:
    """Grbl's ``printFloat(v, 0)``: add 0.5 and truncate (rounds halves up)."""
    return int(value + 0.5) if value >= 0 else -int(-value + 0.5)


@dataclass(frozen=True)
class ModalState:
    """Grbl's G-code parser state (``gc_state.modal`` plus F, S, T).

    ``feed`` is in mm/min in G94 whatever G20/G21 says; in G93 it is the last inverse-time F word
    (1/min) exactly as Grbl keeps it. ``coolant`` is ``"M9"``, ``"M7"``, ``"M8"`` or ``"M7 M8"``.
    """

    motion: str = "G0"      # G0 G1 G2 G3 G80
    plane: str = "G17"      # G17 G18 G19
    units: str = "G21"      # G20 G21
    distance: str = "G90"   # G90 G91
    feed_mode: str = "G94"  # G93 G94
    wcs: str = "G54"        # G54..G59
    spindle: str = "M5"     # M3 M4 M5
    coolant: str = "M9"     # M9 M7 M8 "M7 M8"
    feed: float = 0.0       # mm/min (G94) or 1/min (G93)
    speed: float = 0.0      # S word (rpm or laser power)
    tool: int = 0           # T word

    def gc_report(self) -> str:
        """The ``$G`` report line of Grbl 1.1h, e.g. ``[GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]``."""
        return (f"[GC:{self.motion} {self.wcs} {self.plane} {self.units} {self.distance} {self.feed_mode} "
                f"{self.spindle} {self.coolant} T{self.tool} F{_grbl_int(self.feed)} S{_grbl_int(self.speed)}]")

    def restore_lines(self) -> list[str]:
        """G-code lines that put a freshly reset Grbl (``[GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]``) in this state.

        Every line is valid on its own (no modal group is used twice, nothing needs axis words).
        Two states cannot be set without moving and are left to the caller: motion mode G2/G3
        (the next program line must name it; the lines leave G1 when a feed is set, else G0) and
        the tool number, which Grbl 1.1h resets to T0 on every line without a T word (it is put on
        the last line so it holds until the next line).
        """
        lines: list[str] = []
        first = ["G21", "G94"]
        need_f0 = False
        motion = self.motion
        if motion in ("G2", "G3"):
            motion = "G1" if (self.feed > 0 and self.feed_mode == "G94") else "G0"
        if self.feed_mode == "G94":
            if motion == "G1" and self.feed <= 0:
                first += ["G1", "F1"]  # G1 needs a defined feed; F0 afterwards restores the zero
                need_f0 = True
            else:
                first += [motion, f"F{fmt_num(self.feed)}"]
        else:
            first += [motion, "F1"] if motion == "G1" else [motion]
        lines.append(" ".join(first))
        if need_f0:
            lines.append("F0")
        second = [self.plane, self.distance, self.wcs]
        if self.units == "G20":
            second.append("G20")
        lines.append(" ".join(second))
        lines.append(f"S{fmt_num(self.speed)} {self.spindle}")
        for word in self.coolant.split():  # M7 and M8 share a modal group: one per line
            lines.append(word)
        last = []
        if self.feed_mode == "G93":
            last += ["G93", f"F{fmt_num(self.feed)}"] if self.feed > 0 else ["G93"]
        if self.tool:
            last.append(f"T{self.tool}")
        if last:
            lines.append(" ".join(last))
        return lines


@dataclass(frozen=True)
class Block:
    """One executable thing produced by one source line. Coordinates are machine mm.

    ``kind``: ``rapid`` | ``line`` | ``arc`` | ``dwell`` | ``pause`` (M0) | ``end`` (M2/M30) |
    ``jog`` (``$J=``). ``mode`` is the G/M code that made it: ``G0 G1 G2 G3 G4 G28 G30 M0 M2 M30 $J``.
    ``feed`` is mm/min (G93 inverse time already converted over the block's path length), 0 for
    rapids. ``wco`` is the work offset in force (WCS + G92 + tool length on Z): work = machine - wco.
    """

    kind: str
    line: int
    start: Vec3
    end: Vec3
    feed: float
    mode: str
    center: Vec3 | None = None
    plane: str = "G17"
    dwell: float = 0.0
    wco: Vec3 = (0.0, 0.0, 0.0)
    spindle: str = "M5"
    speed: float = 0.0

    @property
    def is_motion(self) -> bool:
        """True for blocks that move the tool (rapid, line, arc, jog)."""
        return self.kind in ("rapid", "line", "arc", "jog")


__all__ = ["ModalState", "Block", "Vec3", "MM_PER_INCH", "PLANE_AXES", "fmt_num"]
