"""Cut-time estimate: our own G-code re-read by ``cellctl.gcode.Interpreter`` and timed by the shared
kinematic model ``cellctl.motion.estimate_time`` (the same planner as the GRBL simulator). Times s.

No planner lives here: when ``cellctl.motion`` is not available the estimate is ``None``, never a guess.
"""

from __future__ import annotations

import re
from collections.abc import Iterator

from cellctl.gcode import Block, Interpreter, clean_line
from cellctl.profile import MachineProfile

_G64 = re.compile(r"G64(?:P[-+0-9.]+)?")


def iter_blocks(text: str, prof: MachineProfile) -> Iterator[Block]:
    """Blocks (machine mm) of a program run from the work origin at safe Z with G54 = the profile's origin."""
    interp = Interpreter(position=prof.to_machine((0.0, 0.0, prof.safe_z)), wcs={"G54": prof.work_origin})
    for n, raw in enumerate(text.splitlines(), start=1):
        # LinuxCNC's path blending (G64 P) has no Grbl equivalent and does not change the motion model
        line = _G64.sub("", clean_line(raw))
        if line:
            yield from interp.execute(line, n)


def program_blocks(text: str, prof: MachineProfile) -> list[Block]:
    """:func:`iter_blocks` as a list."""
    return list(iter_blocks(text, prof))


def estimate_seconds(text: str, prof: MachineProfile) -> float | None:
    """Estimated run time of a program, s, or None while the shared motion model is unavailable."""
    try:
        from cellctl.motion import estimate_time
    except ImportError:
        return None
    return float(estimate_time(iter_blocks(text, prof), prof.kinematics))


__all__ = ["iter_blocks", "program_blocks", "estimate_seconds"]
