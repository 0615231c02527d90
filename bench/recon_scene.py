"""Benchmark: reconstruction of a rendered 24-view 3072x2048 scene, wall time per stage, peak memory.

Renders the scene with the synthetic camera (unless --frames names an existing capture), then
runs the stages of ``cellctl reconstruct`` in this process, timing each: detection (coded
targets and dots, all frames), orientation (PnP), matching, bundle adjustment with outlier
rejection, precision and report. With --calibrate the camera comes from ``cellctl calibrate``
on the capture's calibration frames (the operator's path); otherwise from truth.json. Prints the
Table 1 figures and the error against truth; writes bench/results/recon_scene[_<scene>].json.

Run: .venv/bin/python bench/recon_scene.py [--scene saddle] [--views 24] [--frames DIR] [--calibrate]
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cellctl.commands.reconstruct import detect_all  # noqa: E402
from cellctl.fsio import atomic_write_text  # noqa: E402
from cellctl.photogrammetry.camera_model import CameraModel, load_camera  # noqa: E402
from cellctl.photogrammetry.plate import load_plate  # noqa: E402
from cellctl.photogrammetry.reconstruct import ReconSettings, reconstruct  # noqa: E402
from cellctl.photogrammetry.report import build_report, write_ply  # noqa: E402


def peak_mb() -> float:
    """Peak resident memory of this process so far, MB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="saddle")
    ap.add_argument("--views", type=int, default=24)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--spurious", type=float, default=0.0)
    ap.add_argument("--frames", type=Path, help="use this capture instead of rendering one")
    ap.add_argument("--calibrate", action="store_true", help="camera from cellctl calibrate, not truth.json")
    ap.add_argument("--refine-intrinsics", default="", help="comma list, as cellctl reconstruct")
    args = ap.parse_args()
    times: dict[str, float] = {}
    frames = args.frames
    tmp = None
    if frames is None:
        from simulators.camera.simulator import SimSettings, simulate

        tmp = tempfile.TemporaryDirectory(prefix="recon_scene_")
        frames = Path(tmp.name) / "frames"
        t = time.perf_counter()
        simulate(frames, SimSettings(scene=args.scene, views=args.views, seed=args.seed, spurious=args.spurious,
                                     calib_views=12 if args.calibrate else 0))
        times["render_s (not part of reconstruct)"] = time.perf_counter() - t
    truth = json.loads((frames / "truth.json").read_text())
    args.scene = truth.get("scene", args.scene)
    args.spurious = float(truth.get("spurious_fraction", args.spurious))
    args.views = len(truth.get("views", [])) or args.views
    if args.calibrate:
        from cellctl.cli import main as cli

        cam_path = frames.parent / "camera.json"
        t = time.perf_counter()
        if cli(["calibrate", str(frames / "calibration"), "-o", str(cam_path)]) != 0:
            raise SystemExit("calibration failed")
        times["calibrate_s"] = time.perf_counter() - t
        cam = load_camera(cam_path)
    else:
        cam = CameraModel(np.array(truth["K"]), np.array(truth["dist"]), tuple(truth["image_size"]))
    plate = load_plate(frames / "plate.json")
    mem_before = peak_mb()
    t = time.perf_counter()
    dets, excluded, n_files = detect_all(frames, cam, plate)
    times["detect_s"] = time.perf_counter() - t
    refine = tuple(n for n in args.refine_intrinsics.split(",") if n)
    t = time.perf_counter()
    model = reconstruct(dets, cam, plate, ReconSettings(refine=refine))
    times["reconstruct_s"] = time.perf_counter() - t
    for k in ("orient_s", "match_s", "adjust_s"):
        times[k] = model.stats[k]
    t = time.perf_counter()
    out = Path(tempfile.mkdtemp(prefix="recon_model_"))
    write_ply(out / "points.ply", model.points, model.sigma, model.n_views)
    report = build_report(model, truth, n_files)
    times["precision_and_report_s"] = time.perf_counter() - t + (model.stats["total_s"] - model.stats["orient_s"]
                                                                 - model.stats["match_s"] - model.stats["adjust_s"])
    times["total_reconstruct_s"] = times["detect_s"] + times["reconstruct_s"] + (time.perf_counter() - t)
    tr = report["truth"]
    res = {
        "scene": args.scene, "views": args.views, "resolution": truth["image_size"], "spurious": args.spurious,
        "camera": "calibrated (cellctl calibrate)" if args.calibrate else "truth",
        "refine_intrinsics": list(refine),
        "times_s": times, "peak_memory_mb": peak_mb(), "peak_memory_before_detect_mb": mem_before,
        "points": report["points"], "rms_px": report["rms_px"], "max_px": report["max_px"],
        "table1": report["table1"], "truth": tr, "stats": model.stats, "excluded_frames": report["excluded_frames"],
        "targets": {"mean_3d_mm_max": 0.02, "max_3d_mm_max": 0.1, "rms_px_max": 0.1},
    }
    for k, v in times.items():
        print(f"{k:36s} {v:8.2f}")
    print(f"peak memory {res['peak_memory_mb']:.0f} MB")
    t1 = report["table1"]
    print("Table 1       X (mm)   Y (mm)   Z (mm)  RMS (px)  max (px)")
    for row in ("Average", "Maximum"):
        print(f"{row:10s} " + " ".join(f"{v:8.4f}" for v in t1[row]))
    if "error_mm" in tr:
        e = tr["error_mm"]
        print(f"vs truth: {tr['matched']} matched, {tr['unmatched_reconstructed']} unmatched, {tr['missing']} missing;"
              f" error mean {e['mean_3d']:.4f} mm, max {e['max_3d']:.4f} mm; RMS residual {report['rms_px']:.4f} px")
    name = "recon_scene" + ("" if args.scene == "saddle" and not args.spurious else f"_{args.scene}") \
        + (f"_sp{args.spurious:g}" if args.spurious else "") + ("_calibrated" if args.calibrate else "") \
        + ("_refined" if refine else "")
    path = ROOT / "bench/results" / f"{name}.json"
    atomic_write_text(path, json.dumps(res, indent=1) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
