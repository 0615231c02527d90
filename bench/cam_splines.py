"""Benchmark: a spline-heavy artwork trace — 1,186 closed SPLINEs (about 1.9 MB) to G-code at the
0.01 mm chord tolerance.

The drawing imitates an Inkscape/Fusion export of a traced picture: every outline a closed cubic
B-spline (clamped, 19-33 control points, some with a kink), blobs with holes inside them, side by
side on a 1300 x 900 mm table. Times ``cellctl cam --no-estimate`` end to end in a child process
beside a bare ``ezdxf.readfile`` of the same file (same run, medians of ``--repeat``). Target: the
pipeline under 5 s. Writes bench/results/cam_splines.json.

    .venv/bin/python bench/cam_splines.py [--splines 1186] [--repeat 3] [--kerf 0.3] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import ezdxf
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"

BARE = """
import sys, time
t, c = time.perf_counter(), time.process_time()
import ezdxf
doc = ezdxf.readfile(sys.argv[1]); n = len(doc.modelspace())
print(time.perf_counter() - t, time.process_time() - c, n)
"""

FULL = """
import sys, time
t, c = time.perf_counter(), time.process_time()
from cellctl.cli import main
rc = main(["cam", sys.argv[1], "-o", sys.argv[2], "--machine", sys.argv[3], "--report", sys.argv[4],
           "--place", "lower-left", "--tolerance", "0.01", "--no-estimate", *sys.argv[5:]])
print(time.perf_counter() - t, time.process_time() - c, rc)
"""


def _blob(rng: np.random.Generator, cx: float, cy: float, r: float, n: int, kink: bool) -> list[tuple]:
    """Control points of a closed wobbly outline (the first point repeated at the end)."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    rad = r * (1 + 0.18 * np.sin(3 * t + rng.uniform(0, 6)) + 0.08 * np.sin(7 * t + rng.uniform(0, 6)))
    pts = [(cx + a * math.cos(b), cy + a * math.sin(b)) for a, b in zip(rad, t)]
    if kink:  # a sharp corner: the control point tripled (C0 there)
        k = n // 2
        pts = pts[:k] + [pts[k], pts[k]] + pts[k:]
    return pts + [pts[0]]


def generate(path: Path, splines: int, seed: int = 14) -> int:
    rng = np.random.default_rng(seed)
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    msp = doc.modelspace()
    count = 0
    cols = 34
    cell = 1240.0 / cols
    k = 0
    while count < splines:
        cx, cy = 25 + (k % cols) * cell, 25 + (k // cols) * cell
        k += 1
        outer = _blob(rng, cx, cy, 0.36 * cell, int(rng.integers(20, 31)), bool(rng.random() < 0.3))
        msp.add_open_spline(outer, degree=3)
        count += 1
        if count < splines and rng.random() < 0.75:  # a hole inside most outlines
            hole = _blob(rng, cx, cy, 0.14 * cell, int(rng.integers(18, 25)), False)
            msp.add_open_spline(hole, degree=3)
            count += 1
    doc.saveas(path)
    return count


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--splines", type=int, default=1186)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--kerf", type=float, default=0.0, help="cellctl cam --kerf, mm (0: no offset, as before)")
    ap.add_argument("--keep", metavar="DIR", help="also keep the generated drawing here")
    args = ap.parse_args()
    RESULTS.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        dxf = t / "splines.dxf"
        count = generate(dxf, args.splines)
        if args.keep:
            Path(args.keep).mkdir(parents=True, exist_ok=True)
            (Path(args.keep) / "splines.dxf").write_bytes(dxf.read_bytes())
        prof = ROOT / "tests" / "cam" / "profiles" / "table_1300x900.toml"
        bare, full = [], []
        for _ in range(args.repeat):  # interleaved, side by side
            out = subprocess.run([sys.executable, "-c", BARE, str(dxf)], capture_output=True, text=True,
                                 check=True, cwd=ROOT).stdout.split()
            bare.append((float(out[0]), float(out[1])))
            res = subprocess.run([sys.executable, "-c", FULL, str(dxf), str(t / "out.nc"), str(prof),
                                  str(t / "rep.json"), "--kerf", str(args.kerf)], capture_output=True, text=True, cwd=ROOT)
            if res.returncode != 0 or res.stdout.split()[-1] != "0":
                raise SystemExit(f"cellctl cam failed: {res.stderr}")
            full.append((float(res.stdout.split()[-3]), float(res.stdout.split()[-2])))
        rep = json.loads((t / "rep.json").read_text())
        size_mb = dxf.stat().st_size / 1e6
    wall_b, wall_f = statistics.median(b[0] for b in bare), statistics.median(f[0] for f in full)
    cpu_b, cpu_f = statistics.median(b[1] for b in bare), statistics.median(f[1] for f in full)
    result = {
        "splines": count, "kerf_mm": args.kerf, "dxf_mb": round(size_mb, 2), "tolerance_mm": 0.01,
        "bare_readfile_s_median": round(wall_b, 3), "pipeline_s_median": round(wall_f, 3), "target_s": 5.0,
        "bare_readfile_cpu_s_median": round(cpu_b, 3), "pipeline_cpu_s_median": round(cpu_f, 3),
        "ratio_pipeline_to_read": round(wall_f / wall_b, 3),
        "ratio_paired_median": round(statistics.median(f[0] / b[0] for f, b in zip(full, bare)), 3),
        "runs_bare_s": [round(b[0], 3) for b in bare], "runs_pipeline_s": [round(f[0], 3) for f in full],
        "parts": rep["parts"], "holes": rep["holes"], "gcode_lines": rep["gcode_lines"],
        "loadavg_1_5_15_at_start": [round(x, 2) for x in load],
        "loadavg_1_5_15_at_end": [round(x, 2) for x in os.getloadavg()],
        "note": "wall and CPU (process_time) of each child process from before its imports; the machine is "
                "shared, so the CPU time is the better guide to an idle machine",
    }
    print(f"{count} SPLINEs ({size_mb:.2f} MB), tolerance 0.01 mm: bare ezdxf.readfile {wall_b:.2f} s wall / "
          f"{cpu_b:.2f} s CPU, cellctl cam {wall_f:.2f} s wall / {cpu_f:.2f} s CPU (medians; target < 5 s; "
          f"{wall_f / wall_b:.2f}x the bare read); {rep['parts']} parts, {rep['holes']} holes, "
          f"{rep['gcode_lines']} G-code lines; load {load[0]:.2f} -> {os.getloadavg()[0]:.2f}")
    (RESULTS / "cam_splines.json").write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
