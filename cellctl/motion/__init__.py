"""The kinematic model shared by the GRBL simulator, the Modbus simulator, the streamer's ETA and CAM.

:class:`Move` is the unit of work (machine mm, mm/min); :func:`moves_from_blocks` turns interpreted
G-code into moves (arcs as Grbl's chords); :class:`Planner` is a Grbl 1.1h-like look-ahead planner
and trapezoid executor in simulated time; :func:`estimate_time` runs it with an ideal feeder.
"""

from cellctl.motion.estimate import Estimator, estimate_program, estimate_time, estimate_timeline, program_blocks
from cellctl.motion.moves import Move, limit_by_axis, moves_from_blocks, rapid_rate
from cellctl.motion.planner import Planner
from cellctl.motion.profile import block_phases, hold_phases, profile_time

__all__ = ["Move", "moves_from_blocks", "estimate_time", "Estimator", "estimate_timeline", "estimate_program",
           "program_blocks", "Planner", "limit_by_axis", "rapid_rate", "block_phases", "hold_phases",
           "profile_time"]
