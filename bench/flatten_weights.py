"""Benchmark: automatic angle weights against the initial development and the operator's 0.05 (issue 12).

For each surface: the Table-2 means (distance, angle) and total of the initial development / start
layout, of the automatic run (the weight it ended with) and of ``--angle-weight 0.05``; whether the
automatic run is never worse (total; both means on grids). Surfaces: the demo's reconstructed saddle
(tests/data/meshes/recon_saddle_points.ply), the simulator's sculpture (sampled), sphere 17 and 60 deg and
the 1 m saddle (40x40 grids), and the shared meshes bff_hemisphere and bff_spothead.
Writes bench/results/flatten_weights.json.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cellctl.flatten.grid_mesh import flatten_grid, flatten_mesh  # noqa: E402
from cellctl.flatten.meshio import load_geometry  # noqa: E402
from cellctl.flatten.shapes import saddle_patch, sphere_patch  # noqa: E402
from cellctl.flatten.surface import drop_plate_points  # noqa: E402
from cellctl.flatten.surface_pattern import flatten_surface  # noqa: E402
from simulators.camera.scenes import sculpture  # noqa: E402

MESHES = ROOT / "tests" / "data" / "meshes"


def surfaces() -> dict:
    demo, _ = drop_plate_points(load_geometry(MESHES / "recon_saddle_points.ply").vertices, 0.5)
    sc = sculpture()
    u, w = np.meshgrid(np.linspace(0, 1, 25), np.linspace(0, 1, 25))
    sculpt = sc.point(*sc.xy(u.ravel(), w.ravel()))
    out = {
        "demo saddle": lambda aw: flatten_surface(demo, None, (40, 40), aw),
        "sculpture": lambda aw: flatten_surface(sculpt, None, (40, 40), aw),
        "sphere 17 deg": lambda aw: flatten_grid(sphere_patch(1000.0, np.radians(17), np.radians(17), 40, 40), aw),
        "sphere 60 deg": lambda aw: flatten_grid(sphere_patch(1000.0, np.radians(60), np.radians(60), 40, 40), aw),
        "saddle 1 m": lambda aw: flatten_grid(saddle_patch(1000.0, 1000.0, 40, 40), aw),
    }
    for name in ("bff_hemisphere", "bff_spothead"):
        m = load_geometry(MESHES / f"{name}.obj")
        out[name] = lambda aw, m=m: flatten_mesh(m.vertices, m.faces, aw)
    return out


def main() -> int:
    rows = []
    for name, run in surfaces().items():
        auto, op = run(None), run(0.05)
        a0, a1, o1 = auto.solve.rows[0], auto.solve.rows[-1], op.solve.rows[-1]
        both = auto.kind == "grid"
        ok = a1.total <= a0.total and (not both or (a1.dist_mean <= a0.dist_mean and a1.angle_mean <= a0.angle_mean))
        rows.append({"surface": name, "kind": auto.kind, "initial": a0.as_dict(), "auto": a1.as_dict(),
                     "auto_weights": auto.weights, "auto_seconds": auto.seconds, "operator_0.05": o1.as_dict(),
                     "never_worse": ok})
        print(f"{name:15s} initial {a0.dist_mean:8.4f} / {a0.angle_mean:8.4f} ({a0.total:8.4f})  auto "
              f"{a1.dist_mean:8.4f} / {a1.angle_mean:8.4f} ({a1.total:8.4f}) w {auto.weights['angle']:6.3g} "
              f"{auto.seconds:5.2f} s  w=0.05 {o1.dist_mean:8.4f} / {o1.angle_mean:8.4f} ({o1.total:8.4f})  "
              f"never worse: {ok}", flush=True)
    out = Path(__file__).resolve().parent / "results" / "flatten_weights.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"load_average": os.getloadavg()[0], "results": rows}, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
