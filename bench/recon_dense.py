"""Benchmark: dense projected dot grids - render time, reconstruction time and error against dot count.

For each target dot count (default 250, 1000, 2000) the dot pitch is chosen so the scene's projected
grid holds about that many dots (radius pitch / 4.6, at most 2.5 mm), 24 views at 3072x2048 are
rendered by the synthetic camera (in ``--jobs`` processes), and the stages of ``cellctl reconstruct`` run on them with the true
camera: detection of coded targets and dots in ``--jobs`` worker processes (default 2), PnP poses
from the coded targets, epipolar matching of the uncoded dots across the network, bundle adjustment,
precision. Prints per count: dots, matched / missing / unmatched against truth, mean and max 3D
error (mm), render and reconstruction times (wall, and CPU of this process plus its workers), with
the machine's load average (the box is shared: wall times are inflated by the other work) and an
idle-machine estimate of the reconstruction's wall time (detection CPU / min(jobs, cores) + the rest
of the CPU, which runs in one process). Ends with a table. Writes bench/results/recon_dense.json.

Run: .venv/bin/python bench/recon_dense.py [--scene cylinder] [--counts 250,1000,2000] [--views 24] [--jobs 2]
"""

from __future__ import annotations

import argparse
import json
import os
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
from cellctl.photogrammetry.camera_model import CameraModel  # noqa: E402
from cellctl.photogrammetry.plate import default_plate, load_plate  # noqa: E402
from cellctl.photogrammetry.reconstruct import ReconSettings, reconstruct  # noqa: E402
from cellctl.photogrammetry.report import build_report  # noqa: E402
from simulators.camera.render import build_scene  # noqa: E402
from simulators.camera.simulator import SimSettings, dense_dot_grid, simulate  # noqa: E402


def cpu_s() -> float:
    """CPU seconds of this process and its finished children."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def pitch_for(scene: str, count: int) -> float:
    """Grid pitch mm whose projected grid on ``scene`` holds the nearest number of dots to ``count``."""
    plate = default_plate()
    best = None
    for pitch in np.arange(4.0, 60.0, 0.1):
        n = len(build_scene(scene, plate, float(pitch), dense_dot_grid((3072, 2048), float(pitch))[1]).dot_points)
        if best is None or abs(n - count) < abs(best[1] - count):
            best = (float(round(pitch, 1)), n)
    assert best is not None
    return best[0]


def run_one(scene: str, count: int, views: int, jobs: int, seed: int, work: Path) -> dict:
    pitch = pitch_for(scene, count)
    _, radius = dense_dot_grid((3072, 2048), pitch)
    frames = work / f"frames_{count}"
    load0 = os.getloadavg()
    c0, t0 = cpu_s(), time.perf_counter()
    truth = simulate(frames, SimSettings(scene=scene, views=views, seed=seed, dot_pitch=pitch, dot_radius=radius,
                                         calib_views=0, jobs=jobs))
    render = {"wall_s": time.perf_counter() - t0, "cpu_s": cpu_s() - c0}
    cam = CameraModel(np.array(truth["K"]), np.array(truth["dist"]), tuple(truth["image_size"]))
    plate = load_plate(frames / "plate.json")
    c0, t0 = cpu_s(), time.perf_counter()
    dets, excluded, n_files = detect_all(frames, cam, plate, jobs)
    t_det, c_det = time.perf_counter() - t0, cpu_s() - c0
    model = reconstruct(dets, cam, plate, ReconSettings())
    wall, cpu = time.perf_counter() - t0, cpu_s() - c0
    # on an idle machine: the detection's CPU shared by the workers, the rest (matching, adjustment) in one process
    idle = c_det / max(1, min(jobs, os.cpu_count() or 1)) + (cpu - c_det)
    report = build_report(model, truth, n_files)
    tr = report["truth"]
    # points with no true dot within 3 mm: are they dots cut by the part's rim (no single 3D centre) or
    # false matches of the uncoded dots?
    from scipy.spatial import cKDTree

    td = np.array(truth["dots"])
    dist, idx = cKDTree(td).query(model.points)
    far = dist >= 3.0
    on_part = np.array([truth["dot_on"][k] == "surface" for k in idx])
    worst = int(np.argmax(np.where(far, -1.0, dist)))
    by_kind = {kind: {"n": int(sel.sum()), "mean_mm": float(dist[sel].mean()) if sel.any() else None,
                      "max_mm": float(dist[sel].max()) if sel.any() else None}
               for kind, sel in (("part", ~far & on_part), ("plate", ~far & ~on_part))}
    split = np.array(truth["split_dots_xy"]).reshape(-1, 2)
    near_split = int((cKDTree(split).query(model.points[far, :2])[0] < 3.0).sum()) if len(split) and far.any() else 0
    st = model.stats
    return {"target_dots": count, "dot_pitch_mm": pitch, "dot_radius_mm": round(radius, 3), "dots": len(truth["dots"]),
            "dot_observations_detected": st["dots_detected"], "points": len(model.points),
            "matched": tr["matched"], "missing": tr["missing"], "unmatched_reconstructed": tr["unmatched_reconstructed"],
            "unmatched_at_dots_cut_by_the_rim": near_split, "error_by_kind": by_kind,
            "worst_point": {"xyz": model.points[worst].round(3).tolist(), "true": td[idx[worst]].tolist(),
                            "on": truth["dot_on"][idx[worst]], "n_views": int(model.n_views[worst])},
            "error_mean_mm": tr["error_mm"]["mean_3d"], "error_max_mm": tr["error_mm"]["max_3d"],
            "rms_px": report["rms_px"], "render": render,
            "reconstruct": {"wall_s": wall, "cpu_s": cpu, "detect_wall_s": t_det, "detect_cpu_s": c_det,
                            "idle_wall_estimate_s": idle,
                            "match_s": st["match_s"], "adjust_s": st["adjust_s"], "jobs": jobs},
            "loadavg_before": list(load0), "loadavg_after": list(os.getloadavg())}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="cylinder")
    ap.add_argument("--counts", default="250,1000,2000")
    ap.add_argument("--views", type=int, default=24)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "recon_dense.json")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix="recon_dense_") as tmp:
        for count in (int(c) for c in args.counts.split(",")):
            row = run_one(args.scene, count, args.views, args.jobs, args.seed, Path(tmp))
            rows.append(row)
            r, rc = row["render"], row["reconstruct"]
            print(f"{row['dots']:5d} dots (pitch {row['dot_pitch_mm']} mm): matched {row['matched']}, missing "
                  f"{row['missing']}, unmatched {row['unmatched_reconstructed']} ({row['unmatched_at_dots_cut_by_the_rim']} at dots "
                  f"cut by the rim); error mean "
                  f"{row['error_mean_mm']:.4f} max {row['error_max_mm']:.4f} mm (part's dots: max "
                  f"{row['error_by_kind']['part']['max_mm']:.4f} mm; worst {row['worst_point']}); render {r['wall_s']:.1f} s wall / "
                  f"{r['cpu_s']:.1f} s CPU; reconstruct {rc['wall_s']:.1f} s wall / {rc['cpu_s']:.1f} s CPU "
                  f"(detect {rc['detect_wall_s']:.1f} s, match {rc['match_s']:.1f} s, adjust {rc['adjust_s']:.1f} s); "
                  f"load {row['loadavg_before'][0]:.1f}->{row['loadavg_after'][0]:.1f}", flush=True)
    print(f"{'dots':>5} {'matched':>7} {'mean mm':>8} {'max mm':>7} {'recon wall s':>12} {'recon CPU s':>11} "
          f"{'idle est s':>10} {'render wall s':>13} {'render CPU s':>12} {'load 1 min':>10}")
    for row in rows:
        r, rc = row["render"], row["reconstruct"]
        print(f"{row['dots']:5d} {row['matched']:7d} {row['error_mean_mm']:8.4f} {row['error_max_mm']:7.4f} "
              f"{rc['wall_s']:12.1f} {rc['cpu_s']:11.1f} {rc['idle_wall_estimate_s']:10.1f} {r['wall_s']:13.1f} "
              f"{r['cpu_s']:12.1f} {row['loadavg_before'][0]:4.1f}-{row['loadavg_after'][0]:4.1f}")
    doc = {"scene": args.scene, "views": args.views, "resolution": [3072, 2048], "camera": "truth", "rows": rows,
           "targets": {"error_mean_mm": 0.02, "error_max_mm": 0.1, "reconstruct_s": 60, "render_s": 60}}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, json.dumps(doc, indent=1) + "\n")
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
