"""The homing cycle of Grbl 1.1h (``limits_go_home``) as a duration and an end position.

Cycle order as config.h: Z first, then X and Y together. Each cycle seeks the
switch at $25, pulls off $27 at $25, approaches again at $24 (the switch is met
after $27) and pulls off $27 at $25, with the $26 debounce delay after each of
the four phases. Axes move at constant speed (acceleration is ignored here; the
firmware's homing ramps are short against these durations). Status reports are
not answered during homing (the firmware does not run its real-time loop there),
so intermediate positions are never observable and only the timing matters.

Physical frame: the machine coordinates homing establishes; with ``$23`` bit clear
the switch of an axis is at 0 (homing towards +), else at ``-max_travel``.
"""

from __future__ import annotations

from simulators.grbl.settings import GrblSettings

Vec3 = tuple[float, float, float]
CYCLES = ((2,), (0, 1))


def homing_plan(settings: GrblSettings, physical: Vec3) -> tuple[float, Vec3]:
    """(duration s, machine position mm after homing) starting from ``physical`` (mm)."""
    seek = max(settings[25], 1e-6) / 60.0   # mm/s
    feed = max(settings[24], 1e-6) / 60.0
    pulloff = settings[27]
    debounce = settings[26] / 1000.0
    travel = settings.max_travel()
    dir_mask = int(settings[23])
    total = 0.0
    final = list(physical)
    for axes in CYCLES:
        seek_dist = 0.0
        for a in axes:
            negative = bool(dir_mask & (1 << a))
            switch = -travel[a] if negative else 0.0
            seek_dist = max(seek_dist, abs(switch - physical[a]))
            final[a] = switch + pulloff if negative else switch - pulloff
        total += seek_dist / seek + pulloff / seek + pulloff / feed + pulloff / seek + 4 * debounce
    return total, (final[0], final[1], final[2])
