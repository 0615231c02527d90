"""Planner starvation: 2,000 segments of 0.1 mm at F3000, acceleration 1,000 mm/s^2, 115200 baud,
time scale 1 (real time), against the simulator's 15-block planner.

Figures: planner-empty events during the run (the simulator's ``starvations``: the planner ran dry
while moving; target 0) and the achieved feed (200 mm / motion time, simulated clock) against the
look-ahead ceiling — the feed the same planner reaches when it is never starved
(:func:`cellctl.motion.estimate_time`, ideal feeder) and the closed form sqrt(2 a N L).
Character counting and send-response run side by side; a third row models the AVR's own parse time
(2.5 ms a line, ~400 lines/s), which no sender can beat.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time

from grbl_common import median, open_controller, run_job, write

from cellctl.gcode import Interpreter
from cellctl.motion import estimate_time
from cellctl.profile import Kinematics
from simulators.grbl.testing import running_simulator

SEG_MM, N_SEG, FEED, ACC = 0.1, 2000, 3000.0, 1000.0
SETTINGS = {110: 6000.0, 111: 6000.0, 112: 6000.0, 120: ACC, 121: ACC, 122: ACC}


def program() -> list[str]:
    return ["G21G91G94", f"G1F{FEED:.0f}"] + [f"X{SEG_MM}" for _ in range(N_SEG)] + ["G90"]


def ceiling() -> tuple[float, float]:
    kin = Kinematics(max_rate=(6000.0,) * 3, acceleration=(ACC,) * 3)
    it = Interpreter()
    blocks = [b for n, line in enumerate(program(), 1) for b in it.execute(line, n)]
    t = estimate_time(blocks, kin)
    closed = math.sqrt(2 * ACC * kin.planner_blocks * SEG_MM) * 60.0
    return N_SEG * SEG_MM / t * 60.0, min(FEED, closed)


def measure(mode: str, line_time: float) -> dict[str, float]:
    with running_simulator(time_scale=1.0, baud=115200, settings=dict(SETTINGS), line_time=line_time) as sim:
        marks: dict[str, float] = {}
        stop = threading.Event()

        def watch() -> None:      # simulated clock when motion starts and when the last segment completes
            while not stop.is_set():
                snap = sim.snapshot()
                n = len(sim.executed)
                if n >= 1 and "t0" not in marks:
                    marks["t0"] = snap["time"] - 0.0
                if n >= N_SEG and "t1" not in marks:
                    marks["t1"] = snap["time"]
                    return
                time.sleep(0.005)
        th = threading.Thread(target=watch, daemon=True)
        th.start()
        before = sim.snapshot()["starvations"]
        ctl = open_controller(sim.path, send_response=(mode == "send_response"))
        try:
            snap, wall = run_job(ctl, program())
        finally:
            ctl.close()
            stop.set()
            th.join(2)
        assert snap.job == "finished", snap.message
        starv = sim.snapshot()["starvations"] - before
        records = sim.executed
        first_len = math.dist(records[0]["start"], records[0]["end"])
        motion_s = marks["t1"] - marks["t0"]
        # t0 is seen after the first segment completed: add its share back
        feed = (N_SEG - 1) * SEG_MM / motion_s * 60.0 if motion_s > 0 else 0.0
        del first_len
        return {"starvations": float(starv), "achieved_feed": feed, "wall_s": wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--switch-interval", type=float, default=0.0005,
                    help="Python thread switch interval, s (sender, reader and simulator share one process)")
    args = ap.parse_args()
    sys.setswitchinterval(args.switch_interval)
    ideal, closed = ceiling()
    print(f"look-ahead ceiling: {ideal:.0f} mm/min (planner always fed, cellctl.motion), "
          f"closed form min(F, sqrt(2aNL)) = {closed:.0f} mm/min; line rate needed {FEED / 60 / SEG_MM:.0f} lines/s")
    rows = {"char_counting": ("char_counting", 0.0), "send_response": ("send_response", 0.0),
            "char_counting_avr_parse_2.5ms": ("char_counting", 0.0025)}
    runs: dict[str, list[dict[str, float]]] = {k: [] for k in rows}
    for rep in range(args.repeats):
        for name, (mode, lt) in rows.items():
            r = measure(mode, lt)
            runs[name].append(r)
            print(f"run {rep + 1} {name:30s} planner-empty {r['starvations']:4.0f}  feed {r['achieved_feed']:6.0f} "
                  f"mm/min ({100 * r['achieved_feed'] / ideal:5.1f} % of ceiling)")
    summary = {k: {m: median([r[m] for r in v]) for m in v[0]} for k, v in runs.items()}
    print(f"\nmedian of {args.repeats}:")
    for k, s in summary.items():
        print(f"  {k:30s} planner-empty events {s['starvations']:4.0f}   achieved {s['achieved_feed']:6.0f} mm/min "
              f"= {100 * s['achieved_feed'] / ideal:5.1f} % of the {ideal:.0f} mm/min ceiling")
    cc = summary["char_counting"]
    print(f"target 0 planner-empty events (character counting): {'met' if cc['starvations'] == 0 else 'NOT met'}")
    write("grbl_starvation", {"segments": N_SEG, "segment_mm": SEG_MM, "feed": FEED, "acceleration": ACC,
                              "ceiling_feed": ideal, "closed_form_feed": closed, "median": summary, "runs": runs,
                              "met": cc["starvations"] == 0})


if __name__ == "__main__":
    main()
