"""Benchmark: rapid travel on real drawings — file order vs nearest neighbour (fixed start points) vs
nearest neighbour with free start points vs ours (NN + 2-opt with free start points), all under the
same holes-before-outer precedence, measured on the same contours in one run.

Target: ours at least 10 % shorter than nearest neighbour with fixed start points.
Writes bench/results/cam_travel.json.   .venv/bin/python bench/cam_travel.py
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

from cellctl.cam import CamOptions, plan_job
from cellctl.profile import Envelope, load_profile, replace

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data" / "dxf"
RESULTS = ROOT / "bench" / "results"
FILES = ["ez_forms.dxf", "ez_1_polylines.dxf"]


def main() -> int:
    prof = load_profile(None)
    big = replace(prof, envelope=Envelope((-1e7, 0.0), (-1e7, 0.0), (-100.0, 0.0)), work_origin=(-1e7, -1e7, -50.0))
    out = {}
    for name in FILES:
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            res = plan_job(str(DATA / name), big, CamOptions(lead="none", place="lower-left"))
            times.append(time.perf_counter() - t0)
        s = res.stats
        fixed, ours = s["travel_nearest_fixed_mm"], s["travel_tour_mm"]
        out[name] = {
            "contours": s["cuts"], "units": s["units"],
            "file_order_mm": round(s["travel_file_order_mm"], 3),
            "nearest_fixed_start_mm": round(fixed, 3),
            "nearest_free_start_mm": round(s["travel_nearest_free_mm"], 3),
            "ours_mm": round(ours, 3),
            "ours_vs_nearest_fixed_pct_shorter": round(100.0 * (1.0 - ours / fixed), 2),
            "ours_vs_file_order_pct_shorter": round(100.0 * (1.0 - ours / s["travel_file_order_mm"]), 2),
            "program_rapids_mm": round(s["travel_length_mm"], 3),
            "plan_s_median": round(statistics.median(times), 3),
        }
        r = out[name]
        print(f"{name}: {r['contours']} contours; travel file order {r['file_order_mm']:.1f} mm, nearest "
              f"neighbour (fixed starts) {r['nearest_fixed_start_mm']:.1f} mm, NN free starts "
              f"{r['nearest_free_start_mm']:.1f} mm, ours {r['ours_mm']:.1f} mm = "
              f"{r['ours_vs_nearest_fixed_pct_shorter']:.1f} % shorter than NN fixed (target >= 10 %)")
    out["target_pct_shorter_than_nearest_fixed"] = 10.0
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "cam_travel.json").write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
