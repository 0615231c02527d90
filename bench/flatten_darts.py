"""Benchmark: darts or seams (pieces) under a 2 % stretch limit (issue 12) on the 60 deg spherical cap
(R = 1 m, rim 30 deg from the pole) and bff_hemisphere: max / mean distance deformation before and after, darts, cut length,
time. Writes bench/results/flatten_darts.json. Usage: ``bench/flatten_darts.py [LIMIT_PCT]``.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cellctl.flatten.grid_mesh import flatten_mesh  # noqa: E402
from cellctl.flatten.meshio import load_geometry  # noqa: E402
from cellctl.flatten.shapes import spherical_cap  # noqa: E402
from cellctl.flatten.stretch_limit import cuts_report, flatten_with_darts  # noqa: E402


def main() -> int:
    limit = float(sys.argv[1]) / 100 if len(sys.argv) > 1 else 0.02
    hemi = load_geometry(ROOT / "tests" / "data" / "meshes" / "bff_hemisphere.obj")
    cases = {"spherical cap 60 deg (R 1 m)": spherical_cap(1000.0, np.radians(60), 12),
             "bff_hemisphere": (hemi.vertices, hemi.faces)}
    rows = []
    for name, (v, f) in cases.items():
        t = time.perf_counter()
        fl = flatten_mesh(v, f)
        cut, record = flatten_with_darts(fl, limit)
        secs = time.perf_counter() - t
        rep = cuts_report(fl, cut, record, limit)
        rep.pop("piece_vertices", None)
        for c in rep["cuts"]:
            c.pop("path_vertices")
        rows.append({"surface": name, "seconds": secs, **rep})
        b, a = rep["before"], rep["after"]
        kind = rep["cuts"][0]["kind"] if rep["cuts"] else "cut"
        print(f"{name:30s} max {b['dist_max_pct']:7.3f} -> {a['dist_max_pct']:6.3f} %  mean {b['dist_mean_pct']:6.3f} -> "
              f"{a['dist_mean_pct']:6.3f} %  {kind}s {len(rep['cuts']):2d}  pieces {rep['pieces']:2d}  "
              f"cut {rep['total_cut_length_mm']:9.2f}  "
              f"within {limit * 100:g} %: {rep['within_limit']}  {secs:6.1f} s", flush=True)
    out = Path(__file__).resolve().parent / "results" / "flatten_darts.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"limit_pct": limit * 100, "load_average": os.getloadavg()[0], "results": rows},
                              indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
