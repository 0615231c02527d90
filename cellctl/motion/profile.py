"""Velocity profiles of one planner block: accelerate / cruise / decelerate (Grbl ``st_prep_buffer``).

Pure functions. Speeds mm/s, distances mm, accelerations mm/s^2, times s. A profile is a list of
phases ``(v_start, v_end, length)`` with constant acceleration in each; its duration is
``2 * length / (v_start + v_end)``.
"""

from __future__ import annotations

import math

Phase = tuple[float, float, float]


def _keep(phases: list[Phase]) -> list[Phase]:
    return [p for p in phases if p[2] > 0.0]


def block_phases(v: float, d: float, v_exit: float, v_nom: float, accel: float) -> list[Phase]:
    """Fastest profile over ``d`` mm from speed ``v`` to ``v_exit`` without exceeding ``v_nom``.

    Covers the cases of Grbl's stepper: trapezoid, triangle, cruise, acceleration-only,
    deceleration-only, and the override reduction (``v > v_nom``: decelerate to the new nominal
    first). When ``v_exit`` cannot be reached within ``d`` the block ends at the speed it can reach
    (higher than planned on a deceleration, lower on an acceleration).
    """
    if d <= 0.0:
        return []
    two_ad = 2.0 * accel * d
    v2, ve2, vn2 = v * v, v_exit * v_exit, v_nom * v_nom
    if v > v_nom:  # override reduction
        d1 = (v2 - vn2) / (2.0 * accel)
        dd = (vn2 - ve2) / (2.0 * accel) if v_exit < v_nom else 0.0
        if d1 + dd >= d:
            return [(v, math.sqrt(max(v2 - two_ad, 0.0)), d)]
        return _keep([(v, v_nom, d1), (v_nom, v_nom, d - d1 - dd), (v_nom, min(v_exit, v_nom), dd)])
    if v2 >= ve2 + two_ad:  # deceleration only (cannot even reach v_exit)
        return [(v, math.sqrt(max(v2 - two_ad, 0.0)), d)]
    if ve2 >= v2 + two_ad:  # acceleration only
        return [(v, math.sqrt(v2 + two_ad), d)]
    x = 0.25 * (d * 2.0 + (ve2 - v2) / accel)  # distance where acceleration meets deceleration
    peak2 = v2 + 2.0 * accel * x
    if peak2 <= vn2:  # triangle
        peak = math.sqrt(peak2)
        return _keep([(v, peak, x), (peak, v_exit, d - x)])
    da = (vn2 - v2) / (2.0 * accel)
    dd = (vn2 - ve2) / (2.0 * accel)
    return _keep([(v, v_nom, da), (v_nom, v_nom, d - da - dd), (v_nom, v_exit, dd)])


def hold_phases(v: float, d: float, accel: float) -> tuple[list[Phase], bool]:
    """Feed-hold deceleration from ``v`` over at most ``d`` mm; ``(phases, stops_in_this_block)``."""
    if d <= 0.0:
        return [], v <= 0.0
    stop = v * v / (2.0 * accel)
    if stop <= d:
        return _keep([(v, 0.0, stop)]), True
    return [(v, math.sqrt(v * v - 2.0 * accel * d), d)], False


def phase_time(phase: Phase) -> float:
    """Duration (s) of a constant-acceleration phase."""
    v0, v1, length = phase
    s = v0 + v1
    return 2.0 * length / s if s > 0.0 else math.inf


def profile_time(phases: list[Phase]) -> float:
    """Total duration (s) of a profile."""
    return sum(phase_time(p) for p in phases)


__all__ = ["Phase", "block_phases", "hold_phases", "phase_time", "profile_time"]
