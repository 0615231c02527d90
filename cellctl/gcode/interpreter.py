"""A G-code interpreter with Grbl 1.1h ``gc_execute_line`` semantics, for what a 2D cutter uses.

Pure: text in, :class:`~cellctl.gcode.state.Block` records out, no I/O and no timing. The order of
checks follows Grbl's so that the same bad line gets the same ``error:N``; a rejected line leaves
every part of the state (modes, position, offsets) unchanged. Units inside are mm and mm/min;
positions are machine coordinates. Not supported (``error:20``): probing G38.x, cutter compensation
G41/G42, canned cycles, G43 (G43.1/G49 are), G59.x, M6 and M56.
"""

from __future__ import annotations

import math
import re
from dataclasses import replace

from cellctl.errors import GcodeError
from cellctl.gcode.arcs import arc_sweep
from cellctl.gcode.commands import AX_MOTION, AX_NON_MODAL, AX_NONE, AX_TLO, scan_words
from cellctl.gcode.state import MM_PER_INCH, PLANE_AXES, Block, ModalState, Vec3
from cellctl.gcode.words import clean_line, gcode_error, parse_words

MAX_LINE_NUMBER = 10_000_000
N_COORDINATE_SYSTEM = 6
WCS_NAMES = ("G54", "G55", "G56", "G57", "G58", "G59")

_AX_NONE, _AX_NON_MODAL, _AX_MOTION, _AX_TLO = AX_NONE, AX_NON_MODAL, AX_MOTION, AX_TLO
_ZERO: Vec3 = (0.0, 0.0, 0.0)
_NEEDS_CLEANING = re.compile(r"[a-z\s(;/]")


def _vec(v: tuple[float, ...] | list[float]) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


class Interpreter:
    """Grbl 1.1 parser state machine. ``execute`` one cleaned line at a time.

    ``position`` is where the parser believes the tool is (machine mm) once all blocks so far have
    run; ``wcs`` holds the G54..G59 offsets (machine mm), ``g92`` the G92 offset, ``g28``/``g30`` the
    stored positions, ``tlo`` the G43.1 tool length offset on Z (mm).
    """

    def __init__(self, position: Vec3 | tuple[float, ...] = _ZERO,
                 wcs: dict[str, tuple[float, float, float]] | None = None) -> None:
        self.state = ModalState()
        self.position: Vec3 = _vec(position)
        self.wcs: dict[str, Vec3] = {name: _ZERO for name in WCS_NAMES}
        for name, off in (wcs or {}).items():
            if name not in self.wcs:
                raise GcodeError(f"unknown work coordinate system {name!r} (expected G54..G59)")
            self.wcs[name] = _vec(off)
        self.g92: Vec3 = _ZERO
        self.g28: Vec3 = _ZERO
        self.g30: Vec3 = _ZERO
        self.tlo: float = 0.0
        self.line_number: int = 0

    # ------------------------------------------------------------------ helpers
    def copy(self) -> Interpreter:
        """An independent interpreter with the same state."""
        other = Interpreter(self.position, self.wcs)
        other.state = self.state
        other.g92, other.g28, other.g30, other.tlo = self.g92, self.g28, self.g30, self.tlo
        other.line_number = self.line_number
        return other

    def reset(self) -> None:
        """A soft reset (``gc_init``): modal state, G92 and tool offset cleared; WCS, G28/G30, position kept."""
        self.state = ModalState()
        self.g92 = _ZERO
        self.tlo = 0.0
        self.line_number = 0

    def wco(self) -> Vec3:
        """Work coordinate offset in force (active WCS + G92 + tool length offset on Z), mm."""
        c = self.wcs[self.state.wcs]
        g = self.g92
        return (c[0] + g[0], c[1] + g[1], c[2] + g[2] + self.tlo)

    def work_position(self) -> Vec3:
        """The parser position in work coordinates (mm): machine position minus :meth:`wco`."""
        o = self.wco()
        p = self.position
        return (p[0] - o[0], p[1] - o[1], p[2] - o[2])

    # ------------------------------------------------------------------ entry points
    def execute(self, line: str, line_no: int = 0) -> list[Block]:
        """Execute one line; return the blocks it produces (possibly none).

        ``line`` should be cleaned (:func:`clean_line`); a raw line is cleaned first. ``$J=...`` is a
        jog (see :meth:`jog`); other ``$`` system commands are the controller's, not G-code
        (``error:3``). Raises :class:`GcodeError` with Grbl's code; the state is then unchanged.
        """
        if not line:
            return []
        if _NEEDS_CLEANING.search(line):
            line = clean_line(line)
            if not line:
                return []
        if line[0] == "$":
            if line.startswith("$J="):
                return self.jog(line[3:], line_no)
            raise gcode_error(3, f"{line!r} is a system command, not G-code", line_no)
        try:
            words = parse_words(line)
        except GcodeError as err:
            raise gcode_error(err.code or 1, str(err).split(": ", 1)[-1], line_no) from None
        return self._run(words, line_no, jog=False)

    def jog(self, line: str, line_no: int = 0) -> list[Block]:
        """Execute the part after ``$J=`` of a jog line: one ``jog`` block, modal state untouched.

        Only G90/G91, G20/G21, G53, axis words, F (required) and N are allowed (else ``error:16``
        or ``error:36``); G90/G91 and G20/G21 apply to this jog only. The parser position moves to the
        target (a simulator that cancels a jog sets :attr:`position` to where the tool stopped).
        """
        try:
            words = parse_words(clean_line(line))
        except GcodeError as err:
            raise gcode_error(err.code or 1, str(err).split(": ", 1)[-1], line_no) from None
        return self._run(words, line_no, jog=True)

    # ------------------------------------------------------------------ the parser
    def _run(self, words: list[tuple[str, float]], line_no: int, jog: bool) -> list[Block]:  # noqa: C901
        st = self.state
        fail = lambda code, detail="": gcode_error(code, detail, line_no)  # noqa: E731
        sc = scan_words(words, st, jog, fail)
        motion, plane, units, distance = sc.motion, sc.plane, sc.units, sc.distance
        feed_mode, wcs, spindle, coolant = sc.feed_mode, sc.wcs, sc.spindle, sc.coolant
        non_modal, axis_command, tlo_mode, flow = sc.non_modal, sc.axis_command, sc.tlo_mode, sc.flow
        groups, values, xyz, ijk = sc.groups, sc.values, sc.xyz, sc.ijk

        # ---- step 3: error checks and conversions (Grbl order)
        used: set[str] = set()
        if xyz and not axis_command:
            axis_command = _AX_MOTION
        n_word = values.get("N")
        if n_word is not None and int(n_word) > MAX_LINE_NUMBER:
            raise fail(27, f"N{n_word:g}")
        inch = units == "G20"

        if jog:
            if "F" not in values:
                raise fail(22, "jog needs an F word")
            feed = values["F"] * MM_PER_INCH if inch else values["F"]
        elif feed_mode == "G93":
            if axis_command == _AX_MOTION and motion not in ("G80", "G0") and "F" not in values:
                raise fail(22, "G93 inverse time needs an F word on every feed move")
            feed = values.get("F", 0.0)
        elif st.feed_mode == "G94":
            feed = (values["F"] * MM_PER_INCH if inch else values["F"]) if "F" in values else st.feed
        else:  # switching G93 -> G94: the F word (if any) is taken as is, as Grbl 1.1h does
            feed = values.get("F", 0.0)
        speed = values.get("S", st.speed)

        if non_modal == "G4":
            if "P" not in values:
                raise fail(28, "G4 needs a P word (seconds)")
            used.add("P")

        a0, a1, al = PLANE_AXES[plane]
        if inch:
            xyz = {k: v * MM_PER_INCH for k, v in xyz.items()}

        if axis_command == _AX_TLO and tlo_mode == "G43.1" and set(xyz) != {2}:
            raise fail(37, "G43.1 takes a Z word only")

        coord = self.wcs[wcs]
        pos = self.position
        g92 = self.g92
        tlo = self.tlo
        new_wcs_data: tuple[str, Vec3] | None = None
        new_g92: Vec3 | None = None
        target: list[float] = list(pos)
        home: Vec3 | None = None

        if non_modal == "G10":
            if not xyz:
                raise fail(26, "G10 needs axis words")
            if "P" not in values and "L" not in values:
                raise fail(28, "G10 needs L and P words")
            p = int(values.get("P", 0.0))
            if p > N_COORDINATE_SYSTEM:
                raise fail(29, f"G10 P{p}")
            lval = int(values.get("L", 0.0))
            if lval != 20:
                if lval == 2:
                    if "R" in values:
                        raise fail(20, "G10 L2 R is not supported")
                else:
                    raise fail(20, f"G10 L{lval} (only L2 and L20)")
            used.update("LP")
            name = WCS_NAMES[p - 1] if p > 0 else wcs
            data = list(self.wcs[name])
            for i, v in xyz.items():
                if lval == 20:
                    data[i] = pos[i] - g92[i] - v - (tlo if i == 2 else 0.0)
                else:
                    data[i] = v
            new_wcs_data = (name, _vec(data))
        elif non_modal == "G92":
            if not xyz:
                raise fail(26, "G92 needs axis words")
            new_g92 = _vec([pos[i] - coord[i] - xyz[i] - (tlo if i == 2 else 0.0) if i in xyz else g92[i]
                            for i in range(3)])
        else:
            if axis_command != _AX_TLO and xyz:
                for i, v in xyz.items():
                    if non_modal == "G53":
                        target[i] = v
                    elif distance == "G90":
                        target[i] = v + coord[i] + g92[i] + (tlo if i == 2 else 0.0)
                    else:
                        target[i] = v + pos[i]
            if non_modal in ("G28", "G30"):
                stored = self.g28 if non_modal == "G28" else self.g30
                if xyz:
                    home = _vec([stored[i] if i in xyz else pos[i] for i in range(3)])
                else:
                    home = stored
                    axis_command = _AX_NONE
            elif non_modal == "G53" and motion not in ("G0", "G1"):
                raise fail(30, f"G53 with {motion} active")

        center: Vec3 | None = None
        if motion == "G80":
            if xyz:
                raise fail(31, "axis words with G80 motion cancel")
        elif axis_command == _AX_MOTION:
            if motion == "G0":
                if not xyz:
                    axis_command = _AX_NONE
            else:
                if feed == 0.0:
                    raise fail(22, f"{motion} without a feed rate (F)")
                if motion == "G1":
                    if not xyz:
                        axis_command = _AX_NONE
                else:
                    center = self._arc_center(motion, plane, xyz, ijk, values, target, inch, used, fail)

        # ---- unused words
        used.update("NFST" if not jog else "NF")
        if axis_command:
            used.update("XYZ")
        left = [k for k in values if k not in used]
        if left:
            raise fail(36, "unused " + " ".join(f"{k}{values[k]:g}" for k in left))

        # ---- step 4: execute (nothing above changed the interpreter)
        line_id = int(n_word) if n_word is not None else line_no
        if jog:
            if non_modal not in (None, "G53") or groups - {"G0", "G3", "G6"}:
                raise fail(16, "jog allows only G53, G90/G91, G20/G21, axis words and F")
            if not xyz:
                raise fail(26, "jog needs axis words")
            end = _vec(target)
            blk = Block("jog", line_id, pos, end, feed, "$J", plane=plane, wco=self.wco(),
                        spindle=st.spindle, speed=st.speed)
            self.position = end
            return [blk]

        blocks: list[Block] = []
        tool = int(values["T"]) if "T" in values else 0  # Grbl 1.1h: gc_state.tool = block T (0 if absent)
        wco_now = self.wco()
        if non_modal == "G4":
            blocks.append(Block("dwell", line_id, pos, pos, 0.0, "G4", plane=plane, dwell=values["P"],
                                wco=wco_now, spindle=spindle, speed=speed))
        # modal updates ([11]-[17])
        self.line_number = line_id
        if axis_command == _AX_TLO:
            self.tlo = xyz.get(2, 0.0) if tlo_mode == "G43.1" else 0.0
        if new_wcs_data is not None:
            self.wcs[new_wcs_data[0]] = new_wcs_data[1]
        if new_g92 is not None:
            self.g92 = new_g92
        elif non_modal == "G92.1":
            self.g92 = _ZERO
        new_state = ModalState(motion=motion, plane=plane, units=units, distance=distance, feed_mode=feed_mode,
                               wcs=wcs, spindle=spindle, coolant=_coolant_text(coolant), feed=feed,
                               speed=speed, tool=tool)
        self.state = new_state
        wco_now = self.wco()
        if home is not None:  # G28 / G30: optional intermediate point, then the stored position
            if axis_command:
                mid = _vec(target)
                blocks.append(Block("rapid", line_id, pos, mid, 0.0, non_modal or "G28", plane=plane,
                                    wco=wco_now, spindle=spindle, speed=speed))
                pos = mid
            blocks.append(Block("rapid", line_id, pos, home, 0.0, non_modal or "G28", plane=plane,
                                wco=wco_now, spindle=spindle, speed=speed))
            self.position = pos = home
        elif non_modal == "G28.1":
            self.g28 = pos
        elif non_modal == "G30.1":
            self.g30 = pos
        if motion != "G80" and axis_command == _AX_MOTION:
            end = _vec(target)
            if motion == "G0":
                blocks.append(Block("rapid", line_id, pos, end, 0.0, "G0", plane=plane, wco=wco_now,
                                    spindle=spindle, speed=speed))
            else:
                rate = feed
                if feed_mode == "G93":
                    rate = feed * _path_length(motion, plane, pos, end, center)
                kind = "line" if motion == "G1" else "arc"
                blocks.append(Block(kind, line_id, pos, end, rate, motion, center=center, plane=plane,
                                    wco=wco_now, spindle=spindle, speed=speed))
            self.position = end
        if flow == "M0":
            blocks.append(Block("pause", line_id, self.position, self.position, 0.0, "M0", plane=plane,
                                wco=wco_now, spindle=spindle, speed=speed))
        elif flow in ("M2", "M30"):
            self.state = replace(new_state, motion="G1", plane="G17", distance="G90", feed_mode="G94",
                                 wcs="G54", spindle="M5", coolant="M9")
            blocks.append(Block("end", line_id, self.position, self.position, 0.0, flow, plane="G17",
                                wco=self.wco(), spindle="M5", speed=speed))
        return blocks

    def _arc_center(self, motion: str, plane: str, xyz: dict[int, float], ijk: dict[int, float],
                    values: dict[str, float], target: list[float], inch: bool, used: set[str],
                    fail) -> Vec3:  # type: ignore[no-untyped-def]
        """Grbl's G2/G3 checks (26, 32, 33, 34, 35); the arc centre in machine mm."""
        a0, a1, _ = PLANE_AXES[plane]
        pos = self.position
        if not xyz:
            raise fail(26, f"{motion} needs axis words")
        if a0 not in xyz and a1 not in xyz:
            raise fail(32, f"{motion} needs an axis word in the {plane} plane")
        x = target[a0] - pos[a0]
        y = target[a1] - pos[a1]
        off = [0.0, 0.0, 0.0]
        if "R" in values:
            used.add("R")
            if all(target[i] == pos[i] for i in range(3)):
                raise fail(33, f"{motion} R: target is the current position")
            r = values["R"] * MM_PER_INCH if inch else values["R"]
            h = 4.0 * r * r - x * x - y * y
            if h < 0:
                raise fail(34, f"{motion} R{values['R']:g} is too small for the chord")
            chord = math.hypot(x, y)
            if chord == 0.0:  # only helical travel: Grbl divides by zero here; refuse instead
                raise fail(33, f"{motion} R: start and end coincide in the {plane} plane")
            h = -math.sqrt(h) / chord
            if motion == "G3":
                h = -h
            if r < 0:
                h = -h
            off[a0] = 0.5 * (x - y * h)
            off[a1] = 0.5 * (y + x * h)
        else:
            if a0 not in ijk and a1 not in ijk:
                raise fail(35, f"{motion} needs an offset word in the {plane} plane")
            used.update("IJK")
            for i, v in ijk.items():
                off[i] = v * MM_PER_INCH if inch else v
            tr = math.hypot(x - off[a0], y - off[a1])
            r = math.hypot(off[a0], off[a1])
            delta = abs(tr - r)
            if delta > 0.005 and (delta > 0.5 or delta > 0.001 * r):
                raise fail(33, f"{motion}: radius to start {r:.4f} mm and to end {tr:.4f} mm differ")
        c = [pos[0], pos[1], pos[2]]
        c[a0] += off[a0]
        c[a1] += off[a1]
        return _vec(c)


def _coolant_text(coolant: set[str]) -> str:
    if not coolant:
        return "M9"
    return " ".join(w for w in ("M7", "M8") if w in coolant)


def _path_length(motion: str, plane: str, start: Vec3, end: Vec3, center: Vec3 | None) -> float:
    """Length (mm) of a line or helical arc, for inverse-time feed conversion."""
    if motion == "G1" or center is None:
        return math.dist(start, end)
    a0, a1, al = PLANE_AXES[plane]
    r = math.hypot(start[a0] - center[a0], start[a1] - center[a1])
    sweep = arc_sweep(start, end, center, plane, motion == "G2")
    return math.hypot(sweep * r, end[al] - start[al])


__all__ = ["Interpreter", "PLANE_AXES", "WCS_NAMES"]
