"""The incremental planner (planned pointer, head re-planning) against an independent brute-force plan,
and physical invariants of the executed motion."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings, strategies as st

from cellctl.gcode import Interpreter
from cellctl.motion import Move, Planner, estimate_program, estimate_time, moves_from_blocks
from cellctl.motion.moves import limit_by_axis
from cellctl.profile import Kinematics


def reference_time(moves: list[Move], kin: Kinematics) -> float:
    """Globally optimal plan (all moves buffered), written independently of the Planner.

    Junction limit: v^2 = a_j * delta * s / (1 - s), s = sin(theta/2), a_j the axis-limited
    acceleration along (u2 - u1); entry limited by both neighbours' feeds; forward and backward
    passes; each block timed as the fastest trapezoid between its entry and exit speeds.
    """
    blocks = []
    for m in moves:
        d = [e - s for s, e in zip(m.start, m.end)]
        length = math.sqrt(sum(x * x for x in d))
        u = [x / length for x in d]
        acc = limit_by_axis(kin.acceleration, u)
        vmax = limit_by_axis(kin.max_rate, u) / 60
        vn = vmax if m.rapid else min(m.feed / 60, vmax)
        blocks.append((length, u, acc, vn))
    n = len(blocks)
    lim = [0.0] * (n + 1)  # lim[i]: max speed^2 entering block i; lim[n] = 0 (stop at the end)
    for i in range(1, n):
        u1, u2 = blocks[i - 1][1], blocks[i][1]
        cos_t = -sum(a * b for a, b in zip(u1, u2))
        if cos_t < -0.999999:
            j = math.inf
        elif cos_t > 0.999999:
            j = 0.0
        else:
            jv = [b - a for a, b in zip(u1, u2)]
            jn = math.sqrt(sum(x * x for x in jv))
            aj = limit_by_axis(kin.acceleration, [x / jn for x in jv])
            s = math.sqrt(0.5 * (1 - cos_t))
            j = aj * kin.junction_deviation * s / (1 - s)
        lim[i] = min(j, blocks[i - 1][3] ** 2, blocks[i][3] ** 2)
    v2 = lim[:]
    for i in range(n - 1, -1, -1):  # backward: must be able to slow down to the next entry
        v2[i] = min(v2[i], v2[i + 1] + 2 * blocks[i][2] * blocks[i][0])
    for i in range(n):  # forward: must be able to speed up from the previous entry
        v2[i + 1] = min(v2[i + 1], v2[i] + 2 * blocks[i][2] * blocks[i][0])
    total = 0.0
    for i, (length, _, a, vn) in enumerate(blocks):
        v0, v1 = math.sqrt(v2[i]), math.sqrt(v2[i + 1])
        peak2 = min(vn * vn, (2 * a * length + v0 * v0 + v1 * v1) / 2)
        peak = math.sqrt(peak2)
        da = (peak2 - v0 * v0) / (2 * a)
        dd = (peak2 - v1 * v1) / (2 * a)
        total += (peak - v0) / a + (peak - v1) / a + max(length - da - dd, 0.0) / peak
    return total


point = st.tuples(st.integers(-40, 40), st.integers(-40, 40), st.integers(-3, 0))


@settings(max_examples=120, deadline=None)
@given(pts=st.lists(point, min_size=2, max_size=25, unique=True),
       feeds=st.lists(st.sampled_from([300.0, 1200.0, 3000.0, 8000.0]), min_size=25, max_size=25),
       rapid_mask=st.integers(0, 2**25 - 1), jd=st.sampled_from([0.002, 0.01, 0.05]))
def test_buffered_plan_matches_brute_force_reference(pts, feeds, rapid_mask, jd) -> None:  # type: ignore[no-untyped-def]
    kin = Kinematics(max_rate=(5000.0, 4000.0, 600.0), acceleration=(150.0, 100.0, 30.0),
                     junction_deviation=jd, planner_blocks=64)
    moves = [Move(tuple(map(float, a)), tuple(map(float, b)), feeds[i], bool(rapid_mask >> i & 1))
             for i, (a, b) in enumerate(zip(pts, pts[1:]))]
    assert estimate_time(moves, kin) == pytest.approx(reference_time(moves, kin), rel=1e-7)


@settings(max_examples=40, deadline=None)
@given(pts=st.lists(point, min_size=3, max_size=40, unique=True), dt=st.sampled_from([0.0007, 0.003, 0.011]))
def test_executed_motion_respects_acceleration_and_feed(pts, dt) -> None:  # type: ignore[no-untyped-def]
    kin = Kinematics(max_rate=(3000.0,) * 3, acceleration=(80.0,) * 3, junction_deviation=0.02, planner_blocks=6)
    moves = [Move(tuple(map(float, a)), tuple(map(float, b)), 2400.0) for a, b in zip(pts, pts[1:])]
    p = Planner(kin, moves[0].start)
    todo = list(moves)
    done: list[Move] = []
    prev_pos, prev_v = p.position, 0.0
    t = 0.0
    amax = 80.0 * math.sqrt(3)  # axis-limited acceleration can reach a*sqrt(3) on a diagonal
    while todo or not p.is_empty():
        while todo and p.free() > 0:
            p.push(todo.pop(0))
        done += p.advance(dt)
        t += dt
        v = p.speed / 60
        pos = p.position
        assert v <= 40.0 + 1e-9                                  # F2400
        assert abs(v - prev_v) <= amax * dt + 1e-6              # |dv/dt| <= a
        assert math.dist(pos, prev_pos) <= (max(v, prev_v) + amax * dt) * dt + 1e-9  # no jumps
        prev_pos, prev_v = pos, v
        assert t < 600
    assert done == moves and p.position == moves[-1].end


def test_arc_blocks_become_grbl_chords_and_time_matches_program() -> None:
    kin = Kinematics(arc_tolerance=0.002)
    it = Interpreter()
    blocks = it.execute("G2 X20 Y0 I10 J0 F300", 1)
    moves = moves_from_blocks(blocks, kin)
    n = math.floor(0.5 * math.pi * 10 / math.sqrt(0.002 * (20 - 0.002)))
    assert len(moves) == n and moves[-1].end == (20.0, 0.0, 0.0) and moves[-1].last
    assert not moves[0].last and moves[0].block is blocks[0]
    assert all(math.hypot(m.end[0] - 10, m.end[1]) == pytest.approx(10) for m in moves)
    t = estimate_program(["G2 X20 Y0 I10 J0 F300"], kin)
    assert t == pytest.approx(estimate_time(blocks, kin)) and t == pytest.approx(estimate_time(moves, kin))
    assert t > math.pi * 10 / 5.0  # at least the half circle at F300 (5 mm/s)
    assert t < math.pi * 10 / 5.0 + 2.0


def test_program_with_dwell_and_pause_sync_points() -> None:
    kin = Kinematics()
    prog = ["G1 X10 F300", "G4 P2", "G1 X20", "M0", "G0 X0", "M2"]
    t = estimate_program(prog, kin)
    leg = 10 / 5.0 + 5.0 / 10.0  # 10 mm at 5 mm/s, a = 10 mm/s^2
    rapid = 20 / (500 / 60) + (500 / 60) / 10.0
    assert t == pytest.approx(2 * leg + 2.0 + rapid, rel=1e-9)
