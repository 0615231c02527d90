"""Benchmark: splines inside a block inserted many times — the block cache of ``dxf_import``.

A block of 6 closed cubic SPLINEs (a logo) inserted 200 times, each rotated: 1,200 spline copies.
Times ``load_drawing`` (read + fit at 0.01 mm, CPU time, imports done) with the per-block fit cache
and without it (every copy fitted), interleaved, medians of ``--repeat``. Writes
bench/results/cam_blocks.json.

    .venv/bin/python bench/cam_blocks.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import ezdxf
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from bench.cam_splines import _blob  # noqa: E402
import cellctl.cam.dxf_import as di  # noqa: E402

RESULTS = ROOT / "bench" / "results"


def generate(path: Path, inserts: int = 200) -> None:
    rng = np.random.default_rng(3)
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    blk = doc.blocks.new("LOGO")
    for k in range(6):
        blk.add_open_spline(_blob(rng, 15 * k, 0, 6, 24, k % 2 == 0), degree=3)
    msp = doc.modelspace()
    for k in range(inserts):
        msp.add_blockref("LOGO", (100 * (k % 12), 30 * (k // 12)), dxfattribs={"rotation": 7 * k})
    doc.saveas(path)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    RESULTS.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()
    runs: dict[bool, list[float]] = {True: [], False: []}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "logo.dxf"
        generate(path)
        di.load_drawing(path)  # warm: imports
        for _ in range(args.repeat):
            for cache in (True, False):
                di.BLOCK_SPLINE_CACHE = cache
                c = time.process_time()
                d = di.load_drawing(path)
                runs[cache].append(time.process_time() - c)
                segs = len(d.segments)
    on, off = statistics.median(runs[True]), statistics.median(runs[False])
    result = {"spline_copies": 1200, "segments": segs, "cached_cpu_s_median": round(on, 3),
              "uncached_cpu_s_median": round(off, 3), "speedup": round(off / on, 2),
              "loadavg_1_5_15_at_start": [round(x, 2) for x in load0]}
    print(f"1,200 spline copies (6 SPLINEs x 200 INSERTs), read + fit: {on:.2f} s CPU with the block cache, "
          f"{off:.2f} s without ({off / on:.1f}x); load {load0[0]:.2f}")
    (RESULTS / "cam_blocks.json").write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
