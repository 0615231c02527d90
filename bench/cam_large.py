"""Benchmark: a generated 100,000-entity DXF (LINEs and ARCs forming closed parts) to G-code.

Reports the wall time and peak memory (max RSS) of the whole ``cellctl cam`` pipeline beside
ezdxf's bare ``readfile`` of the same file, each in its own child process, same run, median of
``--repeat`` runs. Target: pipeline <= 2x the bare read, peak < 1 GB. Writes bench/results/cam_large.json.

    .venv/bin/python bench/cam_large.py [--entities 100000] [--repeat 3] [--kerf 0.3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import ezdxf

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"

BARE = """
import sys, time, resource
t = time.perf_counter()
import ezdxf
doc = ezdxf.readfile(sys.argv[1]); n = len(doc.modelspace())
dt = time.perf_counter() - t
print(dt, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, n)
"""

FULL = """
import sys, time, resource
t = time.perf_counter()
from cellctl.cli import main
extra = sys.argv[5:]
rc = main(["cam", sys.argv[1], "-o", sys.argv[2], "--machine", sys.argv[3], "--lead", "arc", "--report", sys.argv[4],
           *extra])
dt = time.perf_counter() - t
print(dt, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, rc)
"""

PROFILE = """
[machine]
name = "bench table 3000 mm"
[envelope]
x = [-3000.0, 0.0]
y = [-3000.0, 0.0]
z = [-100.0, 0.0]
[work]
origin = [-3000.0, -3000.0, -50.0]
[kinematics]
max_rate = [20000.0, 20000.0, 2000.0]
acceleration = [1000.0, 1000.0, 300.0]
[cutter]
mode = "knife"
feed = 6000.0
"""


def generate(path: Path, entities: int) -> int:
    """Rounded rectangles (4 LINEs + 4 ARCs each) and every 4th one with a circular hole (2 ARCs)."""
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    msp = doc.modelspace()
    n = 0
    k = 0
    per_row = 120
    while n < entities:
        x0, y0 = 10 + (k % per_row) * 24.0, 10 + (k // per_row) * 24.0
        w, h, r = 18.0, 14.0, 2.0
        msp.add_line((x0 + r, y0), (x0 + w - r, y0))
        msp.add_arc((x0 + w - r, y0 + r), r, 270, 360)
        msp.add_line((x0 + w, y0 + r), (x0 + w, y0 + h - r))
        msp.add_arc((x0 + w - r, y0 + h - r), r, 0, 90)
        msp.add_line((x0 + w - r, y0 + h), (x0 + r, y0 + h))
        msp.add_arc((x0 + r, y0 + h - r), r, 90, 180)
        msp.add_line((x0, y0 + h - r), (x0, y0 + r))
        msp.add_arc((x0 + r, y0 + r), r, 180, 270)
        n += 8
        if k % 4 == 0 and n + 2 <= entities:
            msp.add_arc((x0 + w / 2, y0 + h / 2), 3.0, 0, 180)
            msp.add_arc((x0 + w / 2, y0 + h / 2), 3.0, 180, 360)
            n += 2
        k += 1
    doc.saveas(path)
    return n


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--entities", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--kerf", type=float, default=0.0, help="cellctl cam --kerf, mm (0: no offset, as before)")
    ap.add_argument("--estimate", action="store_true",
                    help="also time one run with the cut-time estimate (cellctl.motion planner simulation)")
    args = ap.parse_args()
    RESULTS.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        dxf = t / "large.dxf"
        t0 = time.perf_counter()
        count = generate(dxf, args.entities)
        gen_s = time.perf_counter() - t0
        prof = t / "table.toml"
        prof.write_text(PROFILE)
        bare, full, timed = [], [], []

        def pipeline(extra: list[str]) -> tuple[float, float]:
            res = subprocess.run([sys.executable, "-c", FULL, str(dxf), str(t / "out.nc"), str(prof),
                                  str(t / "rep.json"), *extra], capture_output=True, text=True, cwd=ROOT)
            if res.returncode != 0 or res.stdout.split()[-1] != "0":
                raise SystemExit(f"cellctl cam failed: {res.stderr}")
            out = res.stdout.split()
            return float(out[-3]), int(out[-2]) / 1024.0

        for _ in range(args.repeat):  # interleaved, side by side
            out = subprocess.run([sys.executable, "-c", BARE, str(dxf)], capture_output=True, text=True,
                                 check=True, cwd=ROOT).stdout.split()
            bare.append((float(out[0]), int(out[1]) / 1024.0))
            full.append(pipeline(["--no-estimate", "--kerf", str(args.kerf)]))
        if args.estimate:
            timed.append(pipeline(["--kerf", str(args.kerf)]))
        rep = json.loads((t / "rep.json").read_text())
        size_mb = dxf.stat().st_size / 1e6
    bare_s = statistics.median(b[0] for b in bare)
    full_s = statistics.median(f[0] for f in full)
    peak = max(f[1] for f in full)
    result = {
        "entities": count, "kerf_mm": args.kerf, "dxf_mb": round(size_mb, 2), "generate_s": round(gen_s, 2),
        "bare_readfile_s_median": round(bare_s, 3), "bare_readfile_peak_mb": round(max(b[1] for b in bare), 1),
        "pipeline_s_median": round(full_s, 3), "pipeline_peak_mb": round(peak, 1),
        "ratio_pipeline_to_read": round(full_s / bare_s, 3),
        "ratio_paired_median": round(statistics.median(f[0] / b[0] for f, b in zip(full, bare)), 3),
        "target_ratio": 2.0, "target_peak_mb": 1024,
        "runs_bare_s": [round(b[0], 3) for b in bare], "runs_pipeline_s": [round(f[0], 3) for f in full],
        "parts": rep["parts"], "holes": rep["holes"], "gcode_lines": rep["gcode_lines"],
        "estimated_time_s": rep["estimated_time_s"], "plan_seconds_last": round(rep["plan_seconds"], 3),
        "pipeline_with_estimate_s": round(timed[0][0], 3) if timed else None,
        "pipeline_with_estimate_peak_mb": round(timed[0][1], 1) if timed else None,
        "loadavg_1_5_15_at_start": [round(x, 2) for x in load0],
        "loadavg_1_5_15_at_end": [round(x, 2) for x in os.getloadavg()],
        "note": "both timed in a fresh process from before their imports: bare = import ezdxf + readfile; "
                "pipeline = cellctl cam --no-estimate end to end (imports, read, chain, nest, order, leads, "
                "G-code, preview-free report); the estimate (shared cellctl.motion planner) is timed separately",
    }
    if timed:
        print(f"with the cut-time estimate (cellctl.motion): {timed[0][0]:.1f} s, peak {timed[0][1]:.0f} MB")
    print(f"{count} entities ({size_mb:.1f} MB): bare ezdxf.readfile {bare_s:.2f} s (median), "
          f"cellctl cam {full_s:.2f} s (median) = {full_s / bare_s:.2f}x the bare read (median of the "
          f"side-by-side pairs {statistics.median(f[0] / b[0] for f, b in zip(full, bare)):.2f}x; target <= 2x); "
          f"peak {peak:.0f} MB (target < 1024 MB)")
    (RESULTS / "cam_large.json").write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
