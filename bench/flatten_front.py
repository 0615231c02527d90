"""Benchmark: the (distance, angle) front of the grid energy on the sphere patches (issue 12).

Part 1 (fast): our Levenberg-Marquardt minimisation at fixed angle weights ``w_a`` from 0.05 to 16,
from the strip development, 40x40 grids (or ``--size N``): final mean / max distance deformation
and mean angular distortion (%), the Table-2 total, whether both means are at most the start's
("both") and whether the total is ("total"); and the automatic weight's result. Each run converges
(LM stops in 3-4 steps; more iterations or a tighter ``ftol`` change nothing at 4 decimals), so the
sweep is the front of the L2 energy itself, not an artefact of stopping early.

Part 2 (``--lp``, slow: about 1-4 minutes per bound at 40x40): bounds over *all* layouts for the
reported (L1) means, by sequential linear programming (HiGHS through scipy.optimize.linprog) on the
linearised strains from the strip development - the problem is nearly linear at these strains; the
bound is re-measured on the resulting layout:

* ``both``: the least mean distance deformation with mean angle <= the start's and max distance
  <= ``--cap`` (%);
* ``total``: the least mean distance deformation with the Table-2 total <= the start's and max
  distance <= ``--cap``.

The linearisation holds only near the development: each step moves a coordinate by at most
``--trust`` x the patch's extent, and a second step with large moves can end worse than the first
(the re-measured figures are what counts).

Usage: ``bench/flatten_front.py [--size 40] [--lp [--steps 2] [--trust 0.02] [--cap %]]
[--shapes sphere17,sphere60]``. Writes bench/results/flatten_front.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cellctl.flatten.develop import develop_grid  # noqa: E402
from cellctl.flatten.energy import Energy  # noqa: E402
from cellctl.flatten.grid_mesh import flatten_grid  # noqa: E402
from cellctl.flatten.metrics import distortion_row  # noqa: E402
from cellctl.flatten.shapes import sphere_patch  # noqa: E402

SHAPES = {"sphere17": (17.0, 0.4), "sphere60": (60.0, 5.95)}   # degrees, default max cap (%)
WEIGHTS = [0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.5, 2.0, 4.0, 8.0, 16.0]


def sweep(grid, initial) -> list[dict]:
    rows = []
    for w in [*WEIGHTS, None]:
        fl = flatten_grid(grid, angle_weight=w)
        r = fl.solve.rows[-1]
        rows.append({"w_angle": fl.weights["angle"], "auto": w is None, "iterations": r.iteration,
                     "dist_mean": r.dist_mean, "dist_max": r.dist_max, "angle_mean": r.angle_mean,
                     "total": r.total, "both": r.dist_mean <= initial.dist_mean and r.angle_mean <= initial.angle_mean,
                     "total_ok": r.total <= initial.total})
    return rows


def lp_bound(grid, mode: str, cap_pct: float, steps: int = 2, trust: float = 0.02) -> dict:
    """Least mean distance deformation (%) under ``mode``'s constraint and max <= cap_pct (%); each
    step moves every coordinate by at most ``trust`` x the patch's extent (mm)."""
    from scipy.optimize import linprog

    energy = dataclasses.replace(Energy.build(grid.vertices, grid.faces(), grid.corner_angles()), w_angle=1.0)
    x = develop_grid(grid, grid.normals())
    trust_mm = trust * float(np.ptp(x, axis=0).max())
    first = distortion_row(energy, x, 0)
    ne, na, nx = len(energy.edges), len(energy.triples), 2 * energy.n_vertices
    t0 = time.perf_counter()
    for _ in range(steps):
        jac, r = energy.jacobian(x), energy.residuals(x)
        j1, j2, r1, r2 = jac[:ne], jac[ne:], r[:ne], r[ne:]
        i1, i2 = sp.identity(ne), sp.identity(na)
        z12, z21 = sp.csr_matrix((ne, na)), sp.csr_matrix((na, ne))
        dist_share = na / ne if mode == "total" else 0.0
        budget = sp.hstack([sp.csr_matrix((1, nx)), sp.csr_matrix(np.full((1, ne), dist_share)),
                            sp.csr_matrix(np.ones((1, na)))])
        a = sp.vstack([sp.hstack([j1, -i1, z12]), sp.hstack([-j1, -i1, z12]),     # t >= |strain|
                       sp.hstack([j2, z21, -i2]), sp.hstack([-j2, z21, -i2]),     # s >= |angle error|
                       budget]).tocsr()
        limit = first.total if mode == "total" else first.angle_mean
        b = np.concatenate([-r1, r1, -r2, r2, [limit / 100 * na]])
        c = np.concatenate([np.zeros(nx), np.full(ne, 1.0 / ne), np.zeros(na)])
        bounds = [(-trust_mm, trust_mm)] * nx + [(0, cap_pct / 100)] * ne + [(0, None)] * na
        res = linprog(c, A_ub=a, b_ub=b, bounds=bounds, method="highs-ipm")
        if res.status != 0:
            return {"mode": mode, "cap_pct": cap_pct, "status": res.message}
        x = x + res.x[:nx].reshape(-1, 2)
    row = distortion_row(energy, x, 1)
    return {"mode": mode, "cap_pct": cap_pct, "lp_mean_pct": float(res.fun * 100), "dist_mean": row.dist_mean,
            "dist_max": row.dist_max, "angle_mean": row.angle_mean, "total": row.total, "flipped": row.flipped,
            "seconds": time.perf_counter() - t0}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=40)
    ap.add_argument("--lp", action="store_true")
    ap.add_argument("--shapes", default=",".join(SHAPES))
    ap.add_argument("--cap", type=float, default=None, help="max distance deformation cap for the LP (%%)")
    ap.add_argument("--steps", type=int, default=2, help="sequential LP steps")
    ap.add_argument("--trust", type=float, default=0.02,
                    help="largest move of a coordinate per LP step, as a fraction of the patch's extent")
    args = ap.parse_args()
    out = []
    for name in args.shapes.split(","):
        deg, cap = SHAPES[name]
        grid = sphere_patch(1000.0, np.radians(deg), np.radians(deg), args.size, args.size)
        energy = Energy.build(grid.vertices, grid.faces(), grid.corner_angles())
        initial = distortion_row(energy, develop_grid(grid, grid.normals()), 0)
        print(f"{name} {args.size}x{args.size}: initial dist {initial.dist_mean:.4f} / {initial.dist_max:.3f} %, "
              f"angle {initial.angle_mean:.4f} %, total {initial.total:.4f}")
        rows = sweep(grid, initial)
        for r in rows:
            tag = "auto" if r["auto"] else "    "
            print(f"  {tag} w_a {r['w_angle']:7.3f}  dist {r['dist_mean']:.4f} / {r['dist_max']:.3f} %  angle "
                  f"{r['angle_mean']:.4f} %  total {r['total']:.4f}  both {'yes' if r['both'] else 'no '}  "
                  f"total {'yes' if r['total_ok'] else 'no'}")
        entry = {"shape": name, "grid": args.size, "initial": initial.as_dict(), "sweep": rows}
        if args.lp:
            entry["lp"] = []
            for mode in ("both", "total"):
                bound = lp_bound(grid, mode, args.cap if args.cap is not None else cap, args.steps, args.trust)
                entry["lp"].append(bound)
                text = (f"dist {bound['dist_mean']:.4f} / {bound['dist_max']:.3f} %  "
                        f"angle {bound['angle_mean']:.4f} %  total {bound['total']:.4f}  "
                        f"({bound['seconds']:.0f} s)" if "dist_mean" in bound else bound["status"])
                print(f"  LP {mode:5s} (max <= {bound['cap_pct']} %): {text}", flush=True)
        out.append(entry)
    path = Path(__file__).resolve().parent / "results" / "flatten_front.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    done = {(e["shape"], e["grid"]) for e in out}          # keep the other shapes' entries of earlier runs
    old = json.loads(path.read_text()) if path.exists() else []
    path.write_text(json.dumps([e for e in old if (e["shape"], e["grid"]) not in done] + out, indent=2) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
