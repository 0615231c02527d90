"""G-code into the motion blocks a Modbus controller takes (pure).

Lines go through :class:`cellctl.gcode.Interpreter` (Grbl semantics, machine coordinates mm).
Arcs become arc blocks when the register map has them and they lie in the XY plane, otherwise
chords within ``arc_tolerance`` mm (:func:`cellctl.gcode.arc_points`). A change of spindle (M3/M4/M5,
S) or coolant (M7/M8/M9) becomes an ``output`` block placed before the line's motion, as Grbl
switches the spindle before it moves. Motion blocks carry the spindle speed in force (laser power).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, field

from cellctl.errors import GcodeError
from cellctl.gcode import Block, Interpreter, ModalState, arc_points
from cellctl.modbus_profiles import MotionBlock, RegisterMap

AUX_SPINDLE_ON, AUX_REVERSE, AUX_MIST, AUX_FLOOD = 1, 2, 4, 8


def aux_bits(state: ModalState) -> int:
    """Aux output mask for a modal state: bit0 spindle on, bit1 reverse (M4), bit2 mist, bit3 flood."""
    bits = 0
    if state.spindle in ("M3", "M4"):
        bits |= AUX_SPINDLE_ON
    if state.spindle == "M4":
        bits |= AUX_REVERSE
    if "M7" in state.coolant:
        bits |= AUX_MIST
    if "M8" in state.coolant:
        bits |= AUX_FLOOD
    return bits


@dataclass
class ModbusProgram:
    """A program as blocks. ``blocks[i].line`` is its source line; ``lines`` the source lines in order."""

    blocks: list[MotionBlock] = field(default_factory=list)
    lines: list[int] = field(default_factory=list)
    gcode_blocks: list[Block] = field(default_factory=list)   # what the interpreter produced (ground truth)

    def last_block_of_line(self) -> dict[int, int]:
        """{source line: index of its last block}: a line is done once that block has executed."""
        return {b.line: i for i, b in enumerate(self.blocks)}


def _output(state: ModalState, line: int) -> MotionBlock:
    on = state.spindle in ("M3", "M4")
    return MotionBlock("output", spindle=state.speed if on else 0.0, aux=aux_bits(state), line=line)


def blocks_for(block: Block, rmap: RegisterMap, state: ModalState, arc_tolerance: float) -> list[MotionBlock]:
    """The Modbus blocks for one interpreter block (machine mm, mm/min, s)."""
    speed = state.speed if state.spindle in ("M3", "M4") else 0.0
    aux = aux_bits(state)
    if block.kind in ("rapid", "line", "jog"):
        kind = "rapid" if block.kind == "rapid" else "line"
        x, y, z = block.end
        return [MotionBlock(kind, x, y, z, 0.0 if kind == "rapid" else block.feed, speed, aux, block.line)]
    if block.kind == "arc":
        assert block.center is not None
        if rmap.has_arcs and block.plane == "G17":
            x, y, z = block.end
            kind = "arc_cw" if block.mode == "G2" else "arc_ccw"
            return [MotionBlock(kind, x, y, z, block.feed, speed, aux, block.line, block.center[0], block.center[1])]
        return [MotionBlock("line", p[0], p[1], p[2], block.feed, speed, aux, block.line)
                for p in arc_points(block, arc_tolerance)]
    if block.kind == "dwell":
        if "dwell" not in rmap.kinds:
            raise GcodeError(f"line {block.line}: the register map has no dwell block for G4", line=block.line)
        x, y, z = block.end
        return [MotionBlock("dwell", x, y, z, 0.0, speed, aux, block.line, dwell=block.dwell)]
    if block.kind == "pause":
        raise GcodeError(f"line {block.line}: {block.mode} (program pause) is not supported on a Modbus cutter",
                         line=block.line)
    return []   # "end": M2/M30 reset the modal state; the output change is handled by the caller


def check_lines(lines: Iterable[tuple[int, str]], rmap: RegisterMap, interpreter: Interpreter,
                arc_tolerance: float = 0.002) -> list[tuple[int, int, str]]:
    """Every line that cannot become blocks for ``rmap``: (source line, Grbl error code or 0, why).

    Like Grbl's ``$C``, a rejected line leaves the interpreter as it was and checking goes on.
    """
    out: list[tuple[int, int, str]] = []
    for number, text in lines:
        try:
            gblocks = interpreter.execute(text, number)
        except GcodeError as err:
            why = re.sub(r"^error:\d+ ", "", str(err)).removesuffix(f" (line {number})")
            out.append((number, err.code or 0, why))
            continue
        try:
            for gb in gblocks:
                blocks_for(gb, rmap, interpreter.state, arc_tolerance)
        except GcodeError as err:
            out.append((number, 0, str(err).removeprefix(f"line {number}: ")))
    return out


def program_blocks(lines: Iterable[tuple[int, str]], rmap: RegisterMap, interpreter: Interpreter,
                   arc_tolerance: float = 0.002, name: str = "program") -> ModbusProgram:
    """Convert (source line, text) pairs; GcodeError names ``name`` and the line."""
    prog = ModbusProgram()
    has_outputs = "output" in rmap.kinds
    for number, text in lines:
        before = interpreter.state
        try:
            gblocks = interpreter.execute(text, number)
        except GcodeError as err:
            raise GcodeError(f"{name}:{number}: {err}", line=number, code=err.code) from err
        after = interpreter.state
        prog.lines.append(number)
        changed = (aux_bits(before), before.speed if before.spindle != "M5" else 0.0) != \
                  (aux_bits(after), after.speed if after.spindle != "M5" else 0.0)
        if changed and has_outputs:
            prog.blocks.append(_output(after, number))
        for gb in gblocks:
            prog.gcode_blocks.append(gb)
            try:
                prog.blocks += blocks_for(gb, rmap, after, arc_tolerance)
            except GcodeError as err:
                raise GcodeError(f"{name}:{err}", line=number) from err
    return prog
