"""Benchmark: circle-grid calibration on real photographs, ours beside OpenCV's, with held-out errors.

For each set in ../shared/data/calib (or tests/data/calib in a fresh clone): detections by
OpenCV's ``findCirclesGrid`` exactly as the set's SOURCE.txt describes, and by ``cellctl``'s board
detector (views found must be the same); then

* OpenCV: ``cv2.calibrateCamera`` flags=0, run to convergence;
* ours, re-detection only: centres re-located in each view rectified to the board plane
  (perspective- and distortion-correct), recalibrated, repeated (Datta, Kim & Kanade 2009);
* ours, full: the same with the board's points released (printing and flatness errors).

RMS is each model's reprojection error against its own points in the ORIGINAL image pixels
(refined points for ours).  Held-out: leave one view out, calibrate on the rest, fit only that
view's pose (for ours after re-locating its centres with the model that never saw it) and
measure its RMS; the figure is the RMS over the views.  Prints both side by side; writes
bench/results/calib_real.json.

Run: .venv/bin/python bench/calib_real.py [--data DIR] [--no-held-out]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cellctl.fsio import atomic_write_text  # noqa: E402
from cellctl.photogrammetry.boards import BoardSpec  # noqa: E402
from cellctl.photogrammetry.calib_refine import held_out_error, opencv_calibration, refine_calibration  # noqa: E402
from cellctl.photogrammetry.circle_refine import canonical_labelling  # noqa: E402

SETS = {  # folder: (pattern, rows, cols, spacing, OpenCV flags as in SOURCE.txt)
    "rosi_kinect_circles10x10": ("circles", 10, 10, 25.4, cv2.CALIB_CB_SYMMETRIC_GRID),
    "abhijit_acircles4x11": ("acircles", 11, 4, 5.0, cv2.CALIB_CB_ASYMMETRIC_GRID),
}


def data_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    shared = ROOT.parent.parent / "shared" / "data" / "calib"
    for cand in (ROOT.parent / "shared" / "data" / "calib", shared,
                 ROOT / "tests" / "data" / "calib"):
        if cand.is_dir():
            return cand
    raise SystemExit("no calibration photographs found; pass --data DIR")


def rms(values) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def run_set(folder: Path, name: str, held_out: bool) -> dict:
    pattern, rows, cols, spacing, cv_flags = SETS[name]
    spec = BoardSpec(pattern, rows, cols, spacing, 0.0)
    files = sorted(folder.glob("*.png"), key=lambda p: (len(p.stem), p.stem))
    grays = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in files]
    size = (grays[0].shape[1], grays[0].shape[0])
    cv_pts, ours_pts, g_used = [], [], []
    for g in grays:
        ok, c = cv2.findCirclesGrid(g, (cols, rows), flags=cv_flags)
        got = spec.detect(g)
        if ok:
            cv_pts.append(c.reshape(-1, 2).astype(np.float64))
        if got is not None:
            ours_pts.append(got[1])
            g_used.append(g)
    obj = spec.object_points()
    fixed = (0, cols - 1, len(obj) - 1)
    out: dict = {"views": len(grays), "detected_opencv": len(cv_pts), "detected_ours": len(ours_pts),
                 "points_per_view": len(obj)}
    if pattern == "circles":
        relabelled = canonical_labelling(g_used, ours_pts, rows, cols)
        release = relabelled is not None
        ours_pts = relabelled or ours_pts
    else:
        release = True
    out["board_released"] = release

    t0 = time.process_time()
    cv_rms, K, dist, _, _ = opencv_calibration(obj, cv_pts, size)
    out["opencv"] = {"rms_px": cv_rms, "K": K.tolist(), "dist": dist.tolist(), "cpu_s": time.process_time() - t0}
    variants = [("ours_redetect", False)] + ([("ours_full", True)] if release else [])
    for key, rel in variants:
        t0 = time.process_time()
        cal = refine_calibration(g_used, obj, ours_pts, size, fixed, release=rel)
        out[key] = {"rms_px": cal.rms_px, "K": cal.K.tolist(), "dist": cal.dist.tolist(), "rounds": cal.rounds,
                    "centres_refined": cal.n_refined, "centres": len(obj) * len(ours_pts),
                    "board_max_deviation_mm": float(np.abs(cal.board - obj).max()),
                    "cpu_s": time.process_time() - t0}
    if held_out:
        t0 = time.process_time()
        out["opencv"]["held_out_px"] = rms(held_out_error(None, obj, cv_pts, size, fixed, "opencv"))
        out["opencv"]["held_out_cpu_s"] = time.process_time() - t0
        for key, rel in variants:
            t0 = time.process_time()
            per = held_out_error(g_used, obj, ours_pts, size, fixed, "refined", release=rel)
            out[key]["held_out_px"] = rms(per)
            out[key]["held_out_per_view_px"] = per
            out[key]["held_out_cpu_s"] = time.process_time() - t0
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", help="folder holding the calibration sets")
    ap.add_argument("--no-held-out", action="store_true", help="skip the leave-one-view-out study")
    args = ap.parse_args()
    base = data_dir(args.data)
    load0 = os.getloadavg()
    results = {"data": str(base), "opencv_version": cv2.__version__, "load_before": load0, "sets": {}}
    for name in SETS:
        if not (base / name).is_dir():
            continue
        r = run_set(base / name, name, not args.no_held_out)
        results["sets"][name] = r
        print(f"\n{name}: views {r['views']}, detected OpenCV {r['detected_opencv']}, ours {r['detected_ours']}")
        print(f"  {'method':<16} {'RMS px':>8} {'ratio':>6} {'held-out px':>12} {'ratio':>6}")
        base_rms, base_ho = r["opencv"]["rms_px"], r["opencv"].get("held_out_px")
        for key in ("opencv", "ours_redetect", "ours_full"):
            if key not in r:
                continue
            v = r[key]
            ho = v.get("held_out_px")
            ho_s = f"{ho:12.4f} {ho / base_ho:6.3f}" if ho is not None else f"{'-':>12} {'':>6}"
            print(f"  {key:<16} {v['rms_px']:8.4f} {v['rms_px'] / base_rms:6.3f} {ho_s}")
    results["load_after"] = os.getloadavg()
    print(f"\nload average before {load0[0]:.1f}, after {results['load_after'][0]:.1f}")
    out = ROOT / "bench" / "results" / "calib_real.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, json.dumps(results, indent=1) + "\n")
    print(f"-> {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
