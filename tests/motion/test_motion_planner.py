"""The planner against analytic kinematics: trapezoids, triangles, junctions, look-ahead, hold, overrides."""

from __future__ import annotations

import math

import pytest

from cellctl.motion import Move, Planner, estimate_time, estimate_timeline
from cellctl.profile import Kinematics

KIN = Kinematics(max_rate=(6000.0, 6000.0, 1000.0), acceleration=(200.0, 200.0, 50.0),
                 junction_deviation=0.01, arc_tolerance=0.002, planner_blocks=15)


def trapezoid_time(length: float, v: float, a: float) -> float:
    """Analytic time (s) of a rest-to-rest move: length mm, cruise v mm/s, acceleration a mm/s^2."""
    if v * v / a >= length:  # never reaches cruise: triangle
        return 2.0 * math.sqrt(length / a)
    return length / v + v / a


def line(a, b, feed=3000.0, rapid=False, n=0) -> Move:  # type: ignore[no-untyped-def]
    return Move(tuple(map(float, a)), tuple(map(float, b)), feed, rapid, n)


def test_single_long_move_is_the_analytic_trapezoid() -> None:
    t = estimate_time([line((0, 0, 0), (300, 0, 0), 3000.0)], KIN)
    assert t == pytest.approx(trapezoid_time(300.0, 50.0, 200.0), rel=1e-9)


def test_short_move_triangle_profile() -> None:
    t = estimate_time([line((0, 0, 0), (2, 0, 0), 6000.0)], KIN)  # 100 mm/s would need 50 mm to reach
    assert t == pytest.approx(2 * math.sqrt(2 / 200.0), rel=1e-9)


def test_axis_limits_projected_on_the_direction() -> None:
    # 45 deg in XZ: Z limits rate (1000 mm/min) and acceleration (50 mm/s^2) -> along the path / cos45
    d = 100.0
    t = estimate_time([line((0, 0, 0), (d, 0, d), 6000.0)], KIN)
    v = 1000.0 / 60 / math.cos(math.pi / 4)
    a = 50.0 / math.cos(math.pi / 4)
    assert t == pytest.approx(trapezoid_time(d * math.sqrt(2), v, a), rel=1e-9)


def test_rapid_runs_at_max_rate_and_feed_is_capped_by_it() -> None:
    t_rapid = estimate_time([line((0, 0, 0), (300, 0, 0), 6000.0, rapid=True)], KIN)
    t_fast_feed = estimate_time([line((0, 0, 0), (300, 0, 0), 99999.0)], KIN)
    assert t_rapid == pytest.approx(trapezoid_time(300.0, 100.0, 200.0))
    assert t_fast_feed == pytest.approx(t_rapid)


def test_right_angle_junction_speed_matches_junction_deviation_formula() -> None:
    p = Planner(KIN)
    p.push(line((0, 0, 0), (50, 0, 0)))
    p.push(line((50, 0, 0), (50, 50, 0)))
    entry = p.plan()[1][1] / 60.0
    # junction vector (-1, 1)/sqrt2: acceleration limit 200 / cos45 per axis
    acc = 200.0 / math.cos(math.pi / 4)
    sin_half = math.sqrt(0.5)
    expect = math.sqrt(acc * 0.01 * sin_half / (1 - sin_half))
    assert entry == pytest.approx(expect, rel=1e-9)
    # the executed speed at the corner is that speed: run to the end of the first block
    speeds = []
    while p.current is not None and p.current.end == (50.0, 0.0, 0.0):
        speeds.append(p.speed / 60.0)
        p.advance(0.0005)
    assert min(speeds[-5:]) == pytest.approx(expect, abs=0.1 + 0.0005 * 200)


def test_reversal_stops_and_collinear_passes_at_full_feed() -> None:
    back = estimate_time([line((0, 0, 0), (50, 0, 0)), line((50, 0, 0), (0, 0, 0))], KIN)
    assert back == pytest.approx(2 * trapezoid_time(50.0, 50.0, 200.0), rel=1e-9)
    straight = estimate_time([line((i * 10, 0, 0), ((i + 1) * 10, 0, 0)) for i in range(10)], KIN)
    assert straight == pytest.approx(trapezoid_time(100.0, 50.0, 200.0), rel=1e-9)


def test_short_segments_limited_by_look_ahead(drive) -> None:  # type: ignore[no-untyped-def]
    kin = Kinematics(max_rate=(20000.0,) * 3, acceleration=(100.0,) * 3, planner_blocks=15)
    seg = 0.2
    moves = [line((i * seg, 0, 0), ((i + 1) * seg, 0, 0), 10000.0) for i in range(1500)]
    p = Planner(kin)
    speeds: list[float] = []
    drive(p, moves, dt=0.001, on_step=lambda pl, t: speeds.append(pl.speed / 60.0))
    middle = speeds[len(speeds) // 3: 2 * len(speeds) // 3]
    ceiling15 = math.sqrt(2 * 100.0 * seg * 15)
    ceiling14 = math.sqrt(2 * 100.0 * seg * 14)
    assert max(middle) <= ceiling15 * 1.001
    assert min(middle) >= ceiling14 * 0.99
    assert p.starvations == 0


def test_estimate_equals_summing_advance(drive) -> None:  # type: ignore[no-untyped-def]
    moves = []
    pts = [(0, 0, 0), (30, 0, 0), (30, 20, 0), (35, 25, 0), (60, 25, -2), (60, 25, 0), (0, 0, 0)]
    for i in range(40):
        a, b = pts[i % (len(pts) - 1)], pts[i % (len(pts) - 1) + 1]
        moves.append(line(a, b, 1500.0 + 100 * (i % 7), rapid=(i % 5 == 0)))
    moves.insert(10, Move(moves[9].end, moves[9].end, 0.0, dwell=0.5, sync=True))
    est = estimate_time(moves, KIN)
    sim, done = drive(Planner(KIN), moves, dt=0.0005)
    assert done == moves
    assert sim == pytest.approx(est, abs=0.002 * len(moves) * 0.0005 + 0.002)


def test_timeline_is_monotone_and_ends_at_total() -> None:
    moves = [line((0, 0, 0), (10, 0, 0)), line((10, 0, 0), (10, 0, 0)), line((10, 0, 0), (10, 10, 0))]
    tl = estimate_timeline(moves, KIN)
    assert len(tl) == 3 and tl == sorted(tl) and tl[-1] == pytest.approx(estimate_time(moves, KIN))


def test_dwell_adds_its_time_and_stops_the_tool() -> None:
    a, b = line((0, 0, 0), (50, 0, 0)), line((50, 0, 0), (100, 0, 0))
    d = Move((50.0, 0.0, 0.0), (50.0, 0.0, 0.0), 0.0, dwell=1.25, sync=True)
    t = estimate_time([a, d, b], KIN)
    assert t == pytest.approx(2 * trapezoid_time(50.0, 50.0, 200.0) + 1.25, rel=1e-9)


def test_hold_stops_within_braking_distance_and_resume_completes(drive) -> None:  # type: ignore[no-untyped-def]
    p = Planner(KIN)
    p.push(line((0, 0, 0), (200, 0, 0), 3000.0))
    p.advance(2.0)  # cruising at 50 mm/s
    v = p.speed / 60.0
    assert v == pytest.approx(50.0)
    x0 = p.position[0]
    p.hold()
    assert p.holding and not p.held
    t = 0.0
    while not p.held:
        p.advance(0.001)
        t += 0.001
        assert t < 5
    stop = p.position[0] - x0
    assert stop == pytest.approx(v * v / (2 * 200.0), abs=1e-6)
    assert t == pytest.approx(v / 200.0, abs=0.002)
    p.advance(3.0)
    assert p.position[0] - x0 == pytest.approx(stop) and p.speed == 0.0
    p.resume()
    assert not p.held
    _, done = drive(p, [])
    assert p.position == (200.0, 0.0, 0.0) and done[-1].end == (200.0, 0.0, 0.0)


def test_hold_decelerates_across_blocks() -> None:
    p = Planner(KIN)
    for i in range(10):
        p.push(line((i * 10, 0, 0), ((i + 1) * 10, 0, 0), 3000.0))
    p.advance(1.5)  # at 50 mm/s after ~66 mm
    x0, v = p.position[0], p.speed / 60.0
    p.hold()
    for _ in range(2000):
        p.advance(0.001)
    assert p.held and p.position[0] - x0 == pytest.approx(v * v / 400.0, abs=1e-6)


def test_resume_is_ignored_until_the_hold_has_stopped() -> None:
    p = Planner(KIN)
    p.push(line((0, 0, 0), (200, 0, 0), 3000.0))
    p.advance(2.0)
    p.hold()
    p.advance(0.05)
    p.resume()  # still decelerating: ignored, as Grbl
    assert p.holding
    p.advance(1.0)
    assert p.held


def test_hold_while_idle_is_immediate_and_blocks_wait_for_resume() -> None:
    p = Planner(KIN)
    p.hold()
    assert p.held
    p.push(line((0, 0, 0), (10, 0, 0)))
    p.advance(1.0)
    assert p.position == (0.0, 0.0, 0.0)
    p.resume()
    p.advance(5.0)
    assert p.position == (10.0, 0.0, 0.0)


@pytest.mark.parametrize("ovr", [10, 50, 150, 200])
def test_feed_override_scales_cruise(ovr: int) -> None:
    p = Planner(KIN)
    p.push(line((0, 0, 0), (1000, 0, 0), 1200.0))
    p.advance(0.5)
    p.feed_override = ovr
    p.advance(3.0)
    assert p.speed == pytest.approx(min(1200.0 * ovr / 100, 6000.0), rel=1e-9)


def test_feed_override_clamped_and_rapid_override() -> None:
    p = Planner(KIN)
    p.feed_override = 500
    assert p.feed_override == 200
    p.feed_override = 1
    assert p.feed_override == 10
    p.push(line((0, 0, 0), (1000, 0, 0), 6000.0, rapid=True))
    p.rapid_override = 25
    p.advance(5.0)
    assert p.speed == pytest.approx(6000.0 * 0.25)
    p.feed_override = 50  # feed override does not touch rapids
    p.advance(1.0)
    assert p.speed == pytest.approx(1500.0)
    with pytest.raises(ValueError):
        p.rapid_override = 30


def test_reset_stops_dead_and_keeps_position() -> None:
    p = Planner(KIN)
    p.push(line((0, 0, 0), (100, 0, 0)))
    p.push(line((100, 0, 0), (100, 100, 0)))
    p.advance(1.0)
    where = p.position
    p.feed_override = 150
    p.reset()
    assert p.is_empty() and p.speed == 0.0 and p.position == where and p.feed_override == 100
    assert p.advance(1.0) == [] and p.position == where


def test_starvation_counted_when_buffer_runs_dry_mid_stream() -> None:
    p = Planner(KIN)
    p.push(line((0, 0, 0), (5, 0, 0)))
    p.advance(10.0)           # ran dry: stopped at the end of its last block
    assert p.starvations == 0
    p.push(line((5, 0, 0), (10, 0, 0)))   # ...and then got more: a stop in the middle of the stream
    assert p.starvations == 1
    p.push(Move((10.0, 0.0, 0.0), (10.0, 0.0, 0.0), 0.0, dwell=0.1, sync=True))
    p.advance(10.0)
    p.push(line((10, 0, 0), (15, 0, 0)))  # after a dwell the stop was planned: not starvation
    assert p.starvations == 1


def test_zero_length_moves_are_reported_in_order() -> None:
    p = Planner(KIN)
    a = line((0, 0, 0), (10, 0, 0), n=1)
    z = line((10, 0, 0), (10, 0, 0), n=2)
    b = line((10, 0, 0), (20, 0, 0), n=3)
    for m in (a, z, b):
        p.push(m)
    done = []
    for _ in range(100):
        done += p.advance(0.1)
    assert [m.line for m in done] == [1, 2, 3]


def test_push_on_full_buffer_is_an_error() -> None:
    from cellctl.errors import CellError
    p = Planner(Kinematics(planner_blocks=2))
    p.push(line((0, 0, 0), (1, 0, 0)))
    p.push(line((1, 0, 0), (2, 0, 0)))
    assert p.free() == 0
    with pytest.raises(CellError):
        p.push(line((2, 0, 0), (3, 0, 0)))


def test_streaming_estimator_equals_estimate_time_over_chunks() -> None:
    from cellctl.motion import Estimator
    moves = [line((i % 7, (i * 3) % 5, 0), ((i + 1) % 7, ((i + 1) * 3) % 5, 0), 2000.0) for i in range(300)]
    est = Estimator(KIN)
    for k in range(0, 300, 37):
        est.add(moves[k:k + 37])
    assert est.finish() == pytest.approx(estimate_time(moves, KIN), rel=1e-12)
    assert est.moves == 300


def test_hold_during_dwell_pauses_it() -> None:
    p = Planner(KIN)
    p.push(Move((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, dwell=1.0, sync=True))
    p.push(line((0, 0, 0), (10, 0, 0)))
    p.advance(0.4)
    p.hold()
    assert p.held and p.dwelling
    p.advance(5.0)
    assert p.dwelling and p.position == (0.0, 0.0, 0.0)
    p.resume()
    p.advance(0.59)
    assert p.dwelling
    p.advance(0.02)
    assert not p.dwelling and p.current is not None and p.current.end == (10.0, 0.0, 0.0)


def test_blocks_pushed_during_hold_are_planned_and_run_after_resume(drive) -> None:  # type: ignore[no-untyped-def]
    p = Planner(KIN)
    p.push(line((0, 0, 0), (100, 0, 0)))
    p.advance(1.0)
    p.hold()
    p.advance(1.0)
    assert p.held
    p.push(line((100, 0, 0), (200, 0, 0)))  # collinear: no stop expected at x = 100 after resume
    p.resume()
    speeds = []
    drive(p, [], dt=0.001, on_step=lambda pl, t: speeds.append((pl.position[0], pl.speed)))
    near_100 = [v for x, v in speeds if 99.0 < x < 101.0]
    assert min(near_100) == pytest.approx(3000.0)
    assert p.position == (200.0, 0.0, 0.0)


def test_override_change_during_hold_and_after() -> None:
    p = Planner(KIN)
    p.push(line((0, 0, 0), (500, 0, 0), 1200.0))
    p.advance(2.0)
    p.hold()
    p.feed_override = 200  # must not speed the hold up
    p.advance(0.01)
    assert p.speed < 1200.0
    p.advance(1.0)
    assert p.held
    p.resume()
    p.advance(2.0)
    assert p.speed == pytest.approx(2400.0)
