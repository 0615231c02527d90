"""Benchmark: cellctl's bundle adjustment on the real BAL problem-49-7776 (Ladybug).

Prints the final cost (1/2 sum r^2, px^2), iterations and wall time (median of runs), and —
when pycolmap is importable (the ``bench`` extra) — runs COLMAP's Ceres bundle adjuster on the
same problem (same observations, DENSE_SCHUR, 1 thread, Ceres' default tolerances) in the same
process and prints the time ratio. Writes bench/results/recon_bal.json.

Run: .venv/bin/python bench/recon_bal.py [--runs N] [--problem FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cellctl.fsio import atomic_write_text  # noqa: E402
from cellctl.photogrammetry.bal import BalProblem, bal_report, load_bal, solve_bal  # noqa: E402

DEFAULT = Path("/work/shared/data/bal/problem-49-7776-pre.txt")
if not DEFAULT.exists():
    DEFAULT = ROOT.parent / "shared/data/bal/problem-49-7776-pre.txt"


def run_colmap(bal: BalProblem) -> dict | None:
    """COLMAP/Ceres on the same problem; None when pycolmap is not installed."""
    try:
        import pycolmap
    except ImportError:
        return None
    p = bal.problem
    flip = np.diag([1.0, -1.0, -1.0])  # BAL looks down -z: p = -P/P.z  ==  COLMAP with y, z flipped
    rec = pycolmap.Reconstruction()
    order = np.argsort(p.obs_cam, kind="stable")
    per_cam: dict[int, list[int]] = {}
    for o in order.tolist():
        per_cam.setdefault(int(p.obs_cam[o]), []).append(o)
    from cellctl.photogrammetry.rotation import rotation_matrices
    rmats = rotation_matrices(p.cams[:, :3])
    slot = {}
    for c in range(len(p.cams)):
        f, k1, k2 = p.cams[c, 6:9]
        cam = pycolmap.Camera(model="RADIAL", width=2000, height=2000, params=[f, 0.0, 0.0, k1, k2], camera_id=c + 1)
        rec.add_camera_with_trivial_rig(cam)
        obs = per_cam.get(c, [])
        kp = p.uv[obs] * np.array([1.0, -1.0])
        img = pycolmap.Image(name=f"cam{c}", keypoints=kp, camera_id=c + 1, image_id=c + 1)
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(flip @ rmats[c]), flip @ p.cams[c, 3:6])
        rec.add_image_with_trivial_frame(img, pose)
        for k, o in enumerate(obs):
            slot[o] = (c + 1, k)
    ids = {}
    for o in range(len(p.uv)):
        pt = int(p.obs_pt[o])
        if pt not in ids:
            ids[pt] = rec.add_point3D(p.points[pt], pycolmap.Track())
        image_id, k = slot[o]
        rec.add_observation(ids[pt], pycolmap.TrackElement(image_id, k))
    opts = pycolmap.BundleAdjustmentOptions()
    opts.refine_principal_point = False
    opts.refine_focal_length = True
    opts.refine_extra_params = True
    so = opts.ceres.solver_options
    so.function_tolerance, so.gradient_tolerance, so.parameter_tolerance = 1e-6, 1e-10, 1e-8
    so.num_threads = 1
    so.linear_solver_type = type(so.linear_solver_type).DENSE_SCHUR
    opts.ceres.auto_select_solver_type = False
    opts.ceres.min_num_residuals_for_cpu_multi_threading = 10**9
    config = pycolmap.BundleAdjustmentConfig()
    for c in range(len(p.cams)):
        config.add_image(c + 1)
    t0, c0 = time.perf_counter(), time.process_time()
    adjuster = pycolmap.create_default_bundle_adjuster(opts, config, rec)
    t1 = time.perf_counter()
    summary = adjuster.solve()
    elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
    solve_only = time.perf_counter() - t1
    s = summary.ceres_summary if hasattr(summary, "ceres_summary") else summary
    out = {"time_s": elapsed, "solve_only_time_s": solve_only, "cpu_s": cpu}
    for key in ("initial_cost", "final_cost", "num_successful_steps", "num_unsuccessful_steps"):
        if hasattr(s, key):
            out[key] = float(getattr(s, key))
    if "final_cost" not in out:
        out["summary"] = str(s)[:400]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", type=Path, default=DEFAULT)
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    bal = load_bal(args.problem)
    ours, theirs = [], []
    for _ in range(args.runs):  # interleaved, so machine load affects both alike
        t0, c0 = time.perf_counter(), time.process_time()
        res = solve_bal(bal)
        ours.append((time.perf_counter() - t0, res, time.process_time() - c0))
        col = run_colmap(bal)
        if col is not None:
            theirs.append(col)
    t_ours = statistics.median(t for t, _, _ in ours)
    cpu_ours = statistics.median(c for _, _, c in ours)
    report = bal_report(bal, ours[-1][1])
    result = {
        "problem": args.problem.name,
        "runs": args.runs,
        "blas_threads_env": os.environ.get("OPENBLAS_NUM_THREADS", "unset"),
        "cellctl": {**report, "time_s_median": t_ours, "time_s_all": [t for t, _, _ in ours],
                    "cpu_s_median": cpu_ours},
        "targets": {"final_cost_max": 13310.0, "ceres_reference_time_s": 1.5},
    }
    print(f"cellctl BA: cost {report['initial_cost']:.1f} -> {report['final_cost']:.2f} px^2, "
          f"{report['iterations']} iterations, RMS {report['rms_px']:.3f} px, "
          f"median {t_ours:.3f} s ({cpu_ours:.3f} s CPU) over {args.runs} runs ({report['dropped_behind_camera']} behind-camera observations dropped)")
    if theirs:
        t_col = statistics.median(c["time_s"] for c in theirs)
        result["colmap_ceres"] = {**theirs[-1], "time_s_median": t_col, "time_s_all": [c["time_s"] for c in theirs]}
        result["time_ratio_cellctl_over_ceres"] = t_ours / t_col
        cpu_col = statistics.median(c["cpu_s"] for c in theirs)
        result["colmap_ceres"]["cpu_s_median"] = cpu_col
        result["cpu_ratio_cellctl_over_ceres"] = cpu_ours / cpu_col
        fc = theirs[-1].get("final_cost", float("nan"))
        t_col_solve = statistics.median(c["solve_only_time_s"] for c in theirs)
        result["colmap_ceres"]["solve_only_time_s_median"] = t_col_solve
        print(f"COLMAP/Ceres BA: final cost {fc:.2f} px^2, median {t_col:.3f} s with its problem set-up, "
              f"{t_col_solve:.3f} s solve only")
        print(f"time ratio cellctl / Ceres = {t_ours / t_col:.2f} wall, {cpu_ours / cpu_col:.2f} CPU "
              f"(CPU {cpu_ours:.3f} s vs {cpu_col:.3f} s)")
    else:
        print("pycolmap not installed: no side-by-side Ceres run (pip install '.[bench]')")
    out = ROOT / "bench/results/recon_bal.json"
    atomic_write_text(out, json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
