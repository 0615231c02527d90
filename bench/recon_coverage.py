"""Benchmark: does the reported precision tell the truth?  Coverage of the 95 % intervals per axis.

Over several synthetic scenes and seeds (rendered by the synthetic camera, cached in --cache),
reconstruct with the true camera, match each point to its true dot (3 mm) and count, per axis,
the points whose true error lies inside the reported 95 % interval (1.96 sigma from the
covariance).  An honest precision covers 95 % +/- 3 %.  Each scene is reconstructed twice: with
the detected centroids as they are, and with the perspective correction of the dot centroids
(``ReconSettings.dot_radius_mm``, :mod:`cellctl.photogrammetry.dot_bias`).  Prints the coverage
per axis and the normalised-error RMS (1 when sigma is right); writes bench/results/recon_coverage.json.

Run: .venv/bin/python bench/recon_coverage.py [--scenes saddle,sphere] [--seeds 1,2,3]
     [--views 12] [--resolution 1536x1024] [--cache DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cellctl.commands.reconstruct import detect_all  # noqa: E402
from cellctl.fsio import atomic_write_text  # noqa: E402
from cellctl.photogrammetry.camera_model import CameraModel  # noqa: E402
from cellctl.photogrammetry.plate import load_plate  # noqa: E402
from cellctl.photogrammetry.reconstruct import ReconSettings, reconstruct  # noqa: E402
from simulators.camera.simulator import SimSettings, simulate  # noqa: E402


def errors_and_sigmas(model, truth: dict) -> tuple[np.ndarray, np.ndarray]:
    """Per matched point the error (n, 3) mm and the reported sigma (n, 3) mm."""
    true = np.asarray(truth["dots"], float)
    d = np.linalg.norm(model.points[:, None, :] - true[None, :, :], axis=2)
    j = d.argmin(axis=1)
    ok = d[np.arange(len(j)), j] < 3.0
    return model.points[ok] - true[j[ok]], model.sigma[ok]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="saddle,sphere")
    ap.add_argument("--seeds", default="1,2")
    ap.add_argument("--views", type=int, default=12)
    ap.add_argument("--resolution", default="1536x1024")
    ap.add_argument("--dot-radius", type=float, default=2.5, help="the simulator's dot radius, mm")
    ap.add_argument("--cache", default=str(Path(os.environ.get("TMPDIR", "/tmp")) / "cellctl_coverage"))
    args = ap.parse_args()
    res = tuple(int(v) for v in args.resolution.split("x"))
    cache = Path(args.cache)
    load0 = os.getloadavg()
    runs, pooled = [], {"plain": ([], []), "corrected": ([], [])}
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
            row = {"scene": scene, "seed": seed}
            for key, radius in (("plain", 0.0), ("corrected", args.dot_radius)):
                model = reconstruct(dets, cam, plate, ReconSettings(dot_radius_mm=radius))
                err, sd = errors_and_sigmas(model, truth)
                pooled[key][0].append(err)
                pooled[key][1].append(sd)
                cover = (np.abs(err) <= 1.96 * sd).mean(axis=0)
                row[key] = {"points": len(err), "coverage_xyz": cover.tolist(),
                            "normalised_rms_xyz": np.sqrt(np.mean((err / sd) ** 2, axis=0)).tolist(),
                            "mean_abs_error_mm": np.abs(err).mean(axis=0).tolist(),
                            "mean_sigma_mm": sd.mean(axis=0).tolist()}
                print(f"{scene} seed {seed} {key:>9}: {len(err)} points, coverage x/y/z "
                      f"{cover[0]:.3f}/{cover[1]:.3f}/{cover[2]:.3f}, normalised RMS "
                      + "/".join(f"{v:.2f}" for v in row[key]["normalised_rms_xyz"]), flush=True)
            runs.append(row)
    summary = {}
    for key, (errs, sds) in pooled.items():
        err, sd = np.vstack(errs), np.vstack(sds)
        cover = (np.abs(err) <= 1.96 * sd).mean(axis=0)
        summary[key] = {"points": len(err), "coverage_xyz": cover.tolist(),
                        "normalised_rms_xyz": np.sqrt(np.mean((err / sd) ** 2, axis=0)).tolist()}
        print(f"ALL {key:>9}: {len(err)} points, coverage x/y/z {cover[0]:.3f}/{cover[1]:.3f}/{cover[2]:.3f} "
              f"(target 0.95 +/- 0.03)")
    load1 = os.getloadavg()
    print(f"load average before {load0[0]:.1f}, after {load1[0]:.1f}")
    out = ROOT / "bench" / "results" / "recon_coverage.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, json.dumps({"views": args.views, "resolution": args.resolution, "runs": runs,
                                       "summary": summary, "load_before": load0, "load_after": load1}, indent=1) + "\n")
    print(f"-> {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
