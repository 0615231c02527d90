"""Benchmark of the shared kinematic model (cellctl.motion).

Figures (medians of several runs, printed and written to bench/results/motion_planner.json):
- estimate_time throughput: moves/s for 100,000 short segments (0.1 mm zig-zag polyline, F3000,
  acceleration 1000 mm/s^2, 15-block look-ahead) - the CAM estimate and the streamer's ETA path;
- Planner.advance cost: microseconds per call when stepped every 2 ms of simulated time, as the
  GRBL simulator does, over the same moves with the buffer kept full;
- the estimate beside the naive length/feed guess for the same zig-zag;
- achieved mean feed on 2,000 collinear 0.1 mm segments at F3000 vs the look-ahead ceiling
  sqrt(2 a L 15) (ideal feeder, so this is the best a streamer can reach).
Run: .venv/bin/python bench/motion_planner.py
"""

from __future__ import annotations

import json
import math
import statistics
import time
from pathlib import Path

from cellctl.motion import Move, Planner, estimate_time
from cellctl.profile import Kinematics

KIN = Kinematics(max_rate=(5000.0, 5000.0, 1000.0), acceleration=(1000.0, 1000.0, 200.0),
                 junction_deviation=0.01, arc_tolerance=0.002, planner_blocks=15)


def zigzag(n: int, seg: float = 0.1) -> list[Move]:
    """A polyline of n segments of length seg mm turning +-20 degrees alternately."""
    moves = []
    x = y = 0.0
    for i in range(n):
        ang = math.radians(20.0 if i % 2 else -20.0)
        nx, ny = x + seg * math.cos(ang), y + seg * math.sin(ang)
        moves.append(Move((x, y, 0.0), (nx, ny, 0.0), 3000.0, line=i + 1))
        x, y = nx, ny
    return moves


def bench_estimate(moves: list[Move], runs: int = 3) -> tuple[float, float]:
    rates, est = [], 0.0
    for _ in range(runs):
        t0 = time.perf_counter()
        est = estimate_time(moves, KIN)
        rates.append(len(moves) / (time.perf_counter() - t0))
    return statistics.median(rates), est


def bench_advance(moves: list[Move], dt: float = 0.002, runs: int = 3) -> tuple[float, float]:
    costs, sim = [], 0.0
    for _ in range(runs):
        p = Planner(KIN)
        todo = iter(moves)
        nxt = next(todo, None)
        calls = 0
        t0 = time.perf_counter()
        while nxt is not None or not p.is_empty():
            while nxt is not None and p.free() > 0:
                p.push(nxt)
                nxt = next(todo, None)
            p.advance(dt)
            calls += 1
        wall = time.perf_counter() - t0
        costs.append(wall / calls * 1e6)
        sim = p.time
    return statistics.median(costs), sim


def main() -> None:
    moves = zigzag(100_000)
    rate, est = bench_estimate(moves)
    adv_us, sim = bench_advance(moves[:20_000])
    straight = [Move((i * 0.1, 0.0, 0.0), ((i + 1) * 0.1, 0.0, 0.0), 3000.0) for i in range(2000)]
    t_straight = estimate_time(straight, KIN)
    mean_feed = 200.0 / t_straight * 60.0
    ceiling = min(math.sqrt(2 * 1000.0 * 0.1 * 15) * 60.0, 3000.0)
    naive = sum(m.length / (m.feed / 60.0) for m in moves)
    out = {
        "naive_length_over_feed_s": round(naive, 3),
        "estimate_moves_per_s": round(rate),
        "estimate_segments": len(moves),
        "estimate_sim_time_s": round(est, 3),
        "advance_us_per_call_dt_2ms": round(adv_us, 2),
        "advance_sim_time_s_20000_moves": round(sim, 3),
        "straight_2000x0.1mm_F3000_mean_feed_mm_min": round(mean_feed, 1),
        "lookahead_ceiling_mm_min": round(ceiling, 1),
    }
    print(f"estimate_time: {rate:,.0f} moves/s over {len(moves):,} x 0.1 mm zig-zag segments "
          f"(simulated {est:.2f} s)")
    print(f"  (a length/feed guess says {naive:.2f} s: the planner's junction and look-ahead limits "
          f"make it {est / naive:.2f}x longer)")
    print(f"Planner.advance: {adv_us:.2f} us per call at dt = 2 ms (20,000 moves, {sim:.2f} s simulated)")
    print(f"2,000 collinear 0.1 mm segments at F3000, a = 1000 mm/s^2: mean feed {mean_feed:.0f} mm/min "
          f"(look-ahead ceiling {ceiling:.0f} mm/min, accel/decel at the ends included)")
    res = Path(__file__).resolve().parent / "results"
    res.mkdir(exist_ok=True)
    (res / "motion_planner.json").write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
