"""Benchmark: does the reported precision tell the truth?  Coverage of the 95 % intervals per axis.

Over several synthetic scenes and seeds (rendered by the synthetic camera, cached in --cache),
detect and reconstruct with the true camera, match each point to its true dot (3 mm) and count,
per axis, the points whose true error lies inside the reported 95 % interval (1.96 sigma from the
covariance, as in the Table-1 report).  An honest precision covers 95 % +/- 3 %.  Each scene is
reconstructed with the default settings (the dots' radius for the perspective correction of their
centroids measured from their image areas) and, for comparison, without that correction
(``dot_radius_mm = 0``).  The error is taken in the base-plate frame as
reported (no alignment to the truth: the plate's coded targets are the datum, as for the operator).
Prints the coverage per axis and the normalised-error RMS (1 when sigma is right) per scene and
pooled; writes bench/results/recon_coverage.json.

Run: .venv/bin/python bench/recon_coverage.py [--scenes saddle,sphere,cylinder,sculpture]
     [--seeds 1,2,3] [--views 12] [--resolution 1536x1024] [--cache DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cellctl.commands.reconstruct import detect_all  # noqa: E402
from cellctl.fsio import atomic_write_text  # noqa: E402
from cellctl.photogrammetry.camera_model import CameraModel  # noqa: E402
from cellctl.photogrammetry.plate import load_plate  # noqa: E402
from cellctl.photogrammetry.reconstruct import ReconSettings, reconstruct  # noqa: E402
from cellctl.photogrammetry.report import Z95  # noqa: E402
from simulators.camera.simulator import SimSettings, simulate  # noqa: E402


def errors_and_sigmas(model, truth: dict) -> tuple[np.ndarray, np.ndarray]:
    """Per matched point the error (n, 3) mm and the reported sigma (n, 3) mm."""
    true = np.asarray(truth["dots"], float)
    d = np.linalg.norm(model.points[:, None, :] - true[None, :, :], axis=2)
    j = d.argmin(axis=1)
    ok = d[np.arange(len(j)), j] < 3.0
    return model.points[ok] - true[j[ok]], model.sigma[ok]


def figures(err: np.ndarray, sd: np.ndarray) -> dict:
    """Coverage of the 95 % intervals and the normalised-error RMS per axis, and the mean errors."""
    return {"points": len(err), "coverage_xyz": (np.abs(err) <= Z95 * sd).mean(axis=0).tolist(),
            "normalised_rms_xyz": np.sqrt(np.mean((err / sd) ** 2, axis=0)).tolist(),
            "mean_error_mm": err.mean(axis=0).tolist(), "mean_abs_error_mm": np.abs(err).mean(axis=0).tolist(),
            "mean_sigma_mm": sd.mean(axis=0).tolist()}


def line(label: str, f: dict) -> str:
    c = f["coverage_xyz"]
    return (f"{label}: {f['points']} points, coverage x/y/z {c[0]:.3f}/{c[1]:.3f}/{c[2]:.3f}, normalised RMS "
            + "/".join(f"{v:.2f}" for v in f["normalised_rms_xyz"]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="saddle,sphere,cylinder,sculpture")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--views", type=int, default=12)
    ap.add_argument("--resolution", default="1536x1024")
    ap.add_argument("--cache", default=str(Path(os.environ.get("TMPDIR", "/tmp")) / "cellctl_coverage"))
    args = ap.parse_args()
    res = tuple(int(v) for v in args.resolution.split("x"))
    cache = Path(args.cache)
    load0 = os.getloadavg()
    t_start = time.perf_counter()
    configs = {"default": ReconSettings(), "no dot correction": replace(ReconSettings(), dot_radius_mm=0.0)}
    runs, pooled = [], {k: ([], []) for k in configs}
    for scene in args.scenes.split(","):
        for seed in (int(s) for s in args.seeds.split(",")):
            folder = cache / f"{scene}_s{seed}_{args.views}v_{args.resolution}"
            if not (folder / "truth.json").exists():
                t0 = time.perf_counter()
                simulate(folder, SimSettings(scene=scene, views=args.views, seed=seed, resolution=res, calib_views=0))
                print(f"rendered {folder.name} in {time.perf_counter() - t0:.0f} s", flush=True)
            truth = json.loads((folder / "truth.json").read_text())
            cam = CameraModel(np.array(truth["K"]), np.array(truth["dist"]), tuple(truth["image_size"]))
            plate = load_plate(folder / "plate.json")
            dets, _, _ = detect_all(folder, cam, plate)
            row: dict = {"scene": scene, "seed": seed}
            for key, settings in configs.items():
                model = reconstruct(dets, cam, plate, settings)
                err, sd = errors_and_sigmas(model, truth)
                pooled[key][0].append(err)
                pooled[key][1].append(sd)
                row[key] = figures(err, sd) | {"sigma_dot_px": model.stats["sigma_dot_px"],
                                               "sigma_control_px": model.stats["sigma_control_px"],
                                               "dot_radius_mm": model.stats["dot_radius_mm"]}
                radius = model.stats["dot_radius_mm"]
                extra = f", dot radius {radius:.3f} mm (true {truth['dot_radius_mm']})" if radius else ""
                print(line(f"{scene} seed {seed} {key:>17}", row[key]) + extra, flush=True)
            runs.append(row)
    summary = {}
    for key, (errs, sds) in pooled.items():
        summary[key] = figures(np.vstack(errs), np.vstack(sds))
        print(line(f"ALL {key:>17}", summary[key]) + " (target 0.95 +/- 0.03)")
    load1 = os.getloadavg()
    wall = time.perf_counter() - t_start
    print(f"{wall:.0f} s; load average before {load0[0]:.1f}, after {load1[0]:.1f}")
    out = ROOT / "bench" / "results" / "recon_coverage.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, json.dumps({"views": args.views, "resolution": args.resolution, "runs": runs,
                                       "summary": summary, "wall_s": wall, "load_before": load0,
                                       "load_after": load1}, indent=1) + "\n")
    print(f"-> {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
