"""Capture benchmark: synthetic-camera render time for 24 views at 3072x2048, and detection time
and accuracy per frame (markers + dots) against the simulator's truth.

Run: .venv/bin/python bench/capture_render.py [--views 24] [--scene saddle] [--resolution 3072x2048] [--jobs 2]
Prints the figures and writes bench/results/capture_render.json.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cellctl.photogrammetry.detect import detect_dots, detect_markers, markers_mask  # noqa: E402
from cellctl.photogrammetry.plate import load_plate  # noqa: E402
from simulators.camera.simulator import SimSettings, simulate  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--views", type=int, default=24)
    ap.add_argument("--scene", default="saddle")
    ap.add_argument("--resolution", default="3072x2048")
    ap.add_argument("--spurious", type=float, default=0.0)
    ap.add_argument("--jobs", type=int, default=2, help="render worker processes")
    args = ap.parse_args()
    res = tuple(int(v) for v in args.resolution.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        t0, c0 = time.perf_counter(), time.process_time()
        truth = simulate(out, SimSettings(scene=args.scene, views=args.views, resolution=res, calib_views=0,
                                          spurious=args.spurious, jobs=args.jobs))
        render_s = time.perf_counter() - t0
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        render_cpu = time.process_time() - c0 + kids.ru_utime + kids.ru_stime   # with the render workers
        plate = load_plate(out / "plate.json")
        t_read, t_mk, t_dot, errs, corner_errs = [], [], [], [], []
        missed = extra = wrong_ids = 0
        for v in truth["views"]:
            t = time.perf_counter()
            gray = cv2.imread(str(out / v["frame"]), cv2.IMREAD_GRAYSCALE)
            t_read.append(time.perf_counter() - t)
            t = time.perf_counter()
            markers = detect_markers(gray, plate)
            t_mk.append(time.perf_counter() - t)
            t = time.perf_counter()
            dots = detect_dots(gray, markers_mask(gray.shape, markers))
            t_dot.append(time.perf_counter() - t)
            for mid, c in markers.items():
                proj = cv2.projectPoints(plate.markers[mid], np.array(v["rvec"]), np.array(v["t"]),
                                         np.array(truth["K"]), np.array(truth["dist"]))[0].reshape(4, 2)
                wrong_ids += int(np.linalg.norm(c - proj, axis=1).max() > 3.0)
                if str(mid) in v["markers"]:
                    corner_errs += list(np.linalg.norm(c - np.array(v["markers"][str(mid)]), axis=1))
            uv = np.array(v["dots"]["uv"])
            full = np.array(v["dots"]["full"]) & (np.array(v["dots"]["incidence_deg"]) <= 75.0)
            d, _ = cKDTree(dots).query(uv[full], distance_upper_bound=2.0)
            errs += list(d[np.isfinite(d)])
            missed += int((~np.isfinite(d)).sum())
            extra += int((cKDTree(uv).query(dots)[0] > 3).sum())
    errs_a, ce = np.array(errs), np.array(corner_errs)
    result = {
        "scene": args.scene, "views": args.views, "resolution": list(res), "spurious": args.spurious,
        "render_total_s": round(render_s, 2), "render_per_view_s": round(render_s / args.views, 3),
        "render_cpu_s": round(render_cpu, 2), "render_jobs": args.jobs, "load_average_1min": round(__import__("os").getloadavg()[0], 2),
        "read_median_s": round(float(np.median(t_read)), 4),
        "detect_markers_median_s": round(float(np.median(t_mk)), 4),
        "detect_dots_median_s": round(float(np.median(t_dot)), 4),
        "dot_error_px": {"n": len(errs_a), "mean": round(float(errs_a.mean()), 4),
                         "median": round(float(np.median(errs_a)), 4), "max": round(float(errs_a.max()), 4)},
        "dots_missed": missed, "detections_not_dots": extra,
        "marker_corner_error_px": {"n": len(ce), "mean": round(float(ce.mean()), 4),
                                   "median": round(float(np.median(ce)), 4), "max": round(float(ce.max()), 4)},
        "wrong_marker_ids": wrong_ids,
    }
    print(json.dumps(result, indent=1))
    dest = Path(__file__).resolve().parent / "results" / "capture_render.json"
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
