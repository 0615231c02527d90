"""Latency from feed hold sent to ``Hold`` reported, at time scale 1 and 115200 baud pacing.

During a real job (long G1 moves at F3000), the controller's ``hold()`` intent writes ``!`` and
asks for a status at once; the latency is the wall time from the intent to the first snapshot whose
state is ``Hold`` (``Hold:1`` decelerating or ``Hold:0`` stopped). Also recorded: time to ``Hold:0``.
Repeated ``--trials`` times (hold, resume); medians quoted. Target < 50 ms.
"""

from __future__ import annotations

import argparse
import time

from grbl_common import median, open_controller, write

from cellctl.machine import Job
from drivers.grbl.program import clean_program
from simulators.grbl.testing import running_simulator

SETTINGS = {110: 5000.0, 111: 5000.0, 112: 5000.0, 120: 500.0, 121: 500.0, 122: 500.0}


def program() -> list[str]:
    lines = ["G21G90G94", "G1F3000"]
    for i in range(400):
        lines.append(f"G1X{-10 - (i % 2) * 150:.1f}Y{-10 - (i % 7) * 20:.1f}")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trials", type=int, default=20)
    args = ap.parse_args()
    to_hold: list[float] = []
    to_stop: list[float] = []
    with running_simulator(time_scale=1.0, baud=115200, settings=dict(SETTINGS)) as sim:
        ctl = open_controller(sim.path)
        try:
            prog = program()
            ctl.start(Job(clean_program(prog), len(prog))).result(10)
            for trial in range(args.trials):
                ctl.wait(lambda s: s.state == "Run" and s.feed is not None and s.feed > 1000, 30)
                time.sleep(0.3)
                t0 = time.perf_counter()
                ctl.hold()
                ctl.wait(lambda s: s.state.startswith("Hold"), 10)
                t1 = time.perf_counter()
                ctl.wait(lambda s: s.state == "Hold:0", 20)
                t2 = time.perf_counter()
                to_hold.append((t1 - t0) * 1000.0)
                to_stop.append((t2 - t0) * 1000.0)
                print(f"trial {trial + 1:2d}: Hold reported after {to_hold[-1]:6.1f} ms, stopped (Hold:0) after "
                      f"{to_stop[-1]:6.1f} ms")
                ctl.resume()
            ctl.stop().result(5)
        finally:
            ctl.close()
    med, worst = median(to_hold), max(to_hold)
    print(f"\nmedian {med:.1f} ms, max {worst:.1f} ms from '!' to Hold reported ({args.trials} trials); "
          f"median {median(to_stop):.0f} ms to a standstill (deceleration at 500 mm/s^2)")
    print(f"target < 50 ms: {'met' if med < 50 else 'NOT met'}")
    write("grbl_hold_latency", {"trials": args.trials, "hold_reported_ms": to_hold, "stopped_ms": to_stop,
                                "median_ms": med, "max_ms": worst, "median_stopped_ms": median(to_stop),
                                "target_ms": 50.0, "met": med < 50})


if __name__ == "__main__":
    main()
