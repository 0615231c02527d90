"""Arc geometry of G2/G3 blocks, and their chords as Grbl 1.1h ``mc_arc`` cuts them.

Angles are radians, lengths mm. The plane's axes follow Grbl: G17 (X, Y; Z linear),
G18 (Z, X; Y linear), G19 (Y, Z; X linear); G2 is clockwise looking down the linear axis.
"""

from __future__ import annotations

import math

from cellctl.gcode.state import PLANE_AXES, Block, Vec3

#: Grbl's ``ARC_ANGULAR_TRAVEL_EPSILON`` (rad): below this an arc counts as a full circle
ARC_ANGULAR_TRAVEL_EPSILON = 5e-7


def arc_sweep(start: Vec3, end: Vec3, center: Vec3, plane: str, clockwise: bool) -> float:
    """Signed angular travel (rad) from start to end about centre; negative for clockwise.

    Like ``mc_arc``: a clockwise arc whose end is at (or within 5e-7 rad past) its start is a full
    -2*pi circle, likewise +2*pi counter-clockwise.
    """
    a0, a1, _ = PLANE_AXES[plane]
    r0, r1 = start[a0] - center[a0], start[a1] - center[a1]
    t0, t1 = end[a0] - center[a0], end[a1] - center[a1]
    ang = math.atan2(r0 * t1 - r1 * t0, r0 * t0 + r1 * t1)
    if clockwise:
        if ang >= -ARC_ANGULAR_TRAVEL_EPSILON:
            ang -= 2.0 * math.pi
    elif ang <= ARC_ANGULAR_TRAVEL_EPSILON:
        ang += 2.0 * math.pi
    return ang


def arc_radius(block: Block) -> float:
    """Radius (mm) from the arc centre to the block's start point, in the block's plane."""
    if block.center is None:
        raise ValueError("not an arc block")
    a0, a1, _ = PLANE_AXES[block.plane]
    return math.hypot(block.start[a0] - block.center[a0], block.start[a1] - block.center[a1])


def arc_length(block: Block) -> float:
    """Path length (mm) of an arc block, helical travel included."""
    if block.center is None:
        raise ValueError("not an arc block")
    _, _, al = PLANE_AXES[block.plane]
    sweep = arc_sweep(block.start, block.end, block.center, block.plane, block.mode == "G2")
    return math.hypot(sweep * arc_radius(block), block.end[al] - block.start[al])


def arc_segments(radius: float, sweep: float, tolerance: float, strict: bool = False) -> int:
    """Grbl's segment count: ``floor(|sweep * r / 2| / sqrt(tol * (2r - tol)))``; 0 means one chord.

    Grbl rounds down, so its chords may sit up to ``tol * ((n + 1) / n)^2`` from the circle;
    ``strict=True`` rounds up instead so that no chord is farther than ``tol``.
    """
    if not tolerance > 0.0:
        raise ValueError(f"arc tolerance must be positive, got {tolerance} mm")
    q = tolerance * (2.0 * radius - tolerance)
    if q <= 0.0:
        return 0
    x = abs(0.5 * sweep * radius) / math.sqrt(q)
    return int(math.ceil(x - 1e-12)) if strict else int(math.floor(x))


def arc_points(block: Block, tolerance: float, strict: bool = False) -> list[Vec3]:
    """The chord end points of an arc block as Grbl's ``mc_arc`` generates them (machine mm).

    Excludes the start point and ends exactly at ``block.end``; ``tolerance`` is Grbl's ``$12``
    (mm), the largest distance of a chord from the circle. Grbl's segment count and equal angular
    steps are used; the points are computed with exact trigonometry (Grbl uses a small-angle
    rotation corrected every 12 segments, a difference below 1e-6 mm). Grbl's rounding lets a
    chord exceed ``tolerance`` slightly (see :func:`arc_segments`); ``strict=True`` guarantees it.
    """
    if block.center is None:
        raise ValueError(f"line {block.line}: {block.mode} block is not an arc")
    a0, a1, al = PLANE_AXES[block.plane]
    s, c, e = block.start, block.center, block.end
    r0, r1 = s[a0] - c[a0], s[a1] - c[a1]
    radius = math.hypot(r0, r1)
    sweep = arc_sweep(s, e, c, block.plane, block.mode == "G2")
    n = arc_segments(radius, sweep, tolerance, strict)
    pts: list[Vec3] = []
    if n > 1:
        theta = sweep / n
        dl = (e[al] - s[al]) / n
        p = [0.0, 0.0, 0.0]
        for i in range(1, n):
            ci, si = math.cos(i * theta), math.sin(i * theta)
            p[a0] = c[a0] + r0 * ci - r1 * si
            p[a1] = c[a1] + r0 * si + r1 * ci
            p[al] = s[al] + i * dl
            pts.append((p[0], p[1], p[2]))
    pts.append(e)
    return pts


__all__ = ["arc_points", "arc_sweep", "arc_length", "arc_radius", "arc_segments", "ARC_ANGULAR_TRAVEL_EPSILON"]
