"""Arcs against analytic circle geometry: centres, sweeps, Grbl's chord count and chord error."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given, settings, strategies as st

from cellctl.gcode import Block, Interpreter, arc_length, arc_points, arc_segments, arc_sweep


def one_arc(line: str, start: tuple[float, float, float] = (0.0, 0.0, 0.0)):
    it = Interpreter(position=start)
    (block,) = it.execute(line, 1)
    return block


def test_ijk_centre_and_half_circle_sweep() -> None:
    b = one_arc("G2 X20 Y0 I10 J0 F100")
    assert b.center == (10, 0, 0)
    assert arc_sweep(b.start, b.end, b.center, "G17", True) == pytest.approx(-math.pi)
    assert arc_length(b) == pytest.approx(10 * math.pi)


def test_full_circle_with_ijk() -> None:
    b = one_arc("G3 X0 Y0 I5 J0 F100")
    assert arc_sweep(b.start, b.end, b.center, "G17", False) == pytest.approx(2 * math.pi)
    pts = arc_points(b, 0.002)
    assert pts[-1] == (0, 0, 0)
    assert max(math.dist(p, (5, 0, 0)) for p in pts) == pytest.approx(5)
    # passes through the far side of the circle
    assert min(math.dist(p, (10, 0, 0)) for p in pts) < 0.3


@pytest.mark.parametrize("r, mode, expect_center", [
    (5.0, "G2", (3.0, -4.0)),   # short way clockwise: centre right of travel
    (5.0, "G3", (3.0, 4.0)),
    (-5.0, "G2", (3.0, 4.0)),   # negative R: the long way round
])
def test_radius_format_centre(r: float, mode: str, expect_center: tuple[float, float]) -> None:
    b = one_arc(f"{mode} X6 Y0 R{r} F100")
    assert b.center[:2] == pytest.approx(expect_center)
    sweep = arc_sweep(b.start, b.end, b.center, "G17", mode == "G2")
    assert abs(sweep) > math.pi if r < 0 else abs(sweep) < math.pi


def test_radius_tolerance_accepts_small_endpoint_mismatch() -> None:
    one_arc("G2 X10.004 Y0 I5 J0 F100")  # 0.004 mm: within Grbl's 0.005 mm


def test_helical_arc_and_segment_count() -> None:
    b = one_arc("G2 X0 Y0 Z-3 I10 J0 F100")
    pts = arc_points(b, 0.01)
    n = arc_segments(10.0, 2 * math.pi, 0.01)
    assert n == math.floor(math.pi * 10 / math.sqrt(0.01 * (20 - 0.01)))
    assert len(pts) == n
    zs = [p[2] for p in pts]
    assert zs == sorted(zs, reverse=True) and zs[-1] == -3
    assert arc_length(b) == pytest.approx(math.hypot(2 * math.pi * 10, 3))


def test_tiny_arc_is_one_chord() -> None:
    b = one_arc("G3 X0.01 Y0.01 I0 J0.01 F100")
    assert arc_points(b, 0.002) == [b.end]


def test_other_planes_chords_stay_on_circle() -> None:
    b = one_arc("G18 G2 X10 Z0 I5 K0 F100")
    pts = arc_points(b, 0.001)
    for p in pts:
        assert p[1] == 0 and math.hypot(p[0] - 5, p[2]) == pytest.approx(5, abs=1e-9)


@settings(max_examples=150, deadline=None)
@given(r=st.floats(0.5, 200), a0=st.floats(-math.pi, math.pi), sweep=st.floats(0.05, 6.2),
       tol=st.sampled_from([0.001, 0.002, 0.01, 0.05]), cw=st.booleans(), strict=st.booleans())
def test_chord_error_within_tolerance(r: float, a0: float, sweep: float, tol: float, cw: bool,
                                      strict: bool) -> None:
    """strict chords stay within tol; Grbl's (rounded-down count n) within tol * ((n+1)/n)^2."""
    assume(tol < r)
    a1 = a0 - sweep if cw else a0 + sweep
    sx, sy = r * math.cos(a0), r * math.sin(a0)
    ex, ey = r * math.cos(a1), r * math.sin(a1)
    # built directly: through G-code text the end would carry read_float's 8-digit rounding
    b = Block("arc", 1, (sx, sy, 0.0), (ex, ey, 0.0), 100.0, "G2" if cw else "G3", center=(0.0, 0.0, 0.0))
    pts = [b.start] + arc_points(b, tol, strict=strict)
    n = len(pts) - 1
    bound = tol if strict else tol * ((max(n, 1) + 1) / n) ** 2 * 1.001  # one chord: count 0 or 1
    c = b.center
    radius = math.hypot(sx - c[0], sy - c[1])
    for p, q in zip(pts, pts[1:]):
        assert math.hypot(p[0] - c[0], p[1] - c[1]) == pytest.approx(radius, abs=1e-5)
        mx, my = (p[0] + q[0]) / 2, (p[1] + q[1]) / 2  # the chord's farthest point from the arc
        sagitta = radius - math.hypot(mx - c[0], my - c[1])
        assert sagitta <= bound + 1e-6
    # chords turn the right way
    cross = (pts[1][0] - c[0]) * (pts[0][1] - c[1]) - (pts[1][1] - c[1]) * (pts[0][0] - c[0])
    assert (cross > 0) == cw or len(pts) == 2
