"""Benchmark: the real disk meshes of /work/shared/data/meshes (boundary-first-flattening inputs).

For each mesh: wall time, start layout, Table-2 figures initial -> final, flipped triangles, the
share of edges beyond a 2 % stretch limit; with libigl installed (the ``bench`` extra), side by side
in the same run: its ARAP (100 iterations, harmonic start, libigl tutorial 503; may fold) and its SLIM
(symmetric Dirichlet, locally injective: the best fold-free anchor; harmonic start on a circle as in
libigl tutorial 710, ``SLIM_ITERATIONS`` iterations - by then its mean edge error changes by less than
1 % per 10 iterations on these meshes). Time ratios ours / SLIM: of the medians of ``REPEATS`` runs,
ours and SLIM's interleaved (so both see the same load), and the median of the paired runs' ratios.
Usage: ``bench/flatten_meshes.py [MESH_NAME ...]``. Writes bench/results/flatten_meshes.json.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cellctl.flatten.grid_mesh import flatten_mesh  # noqa: E402
from cellctl.flatten.meshio import load_geometry  # noqa: E402
from cellctl.flatten.stretch_limit import stretch_report  # noqa: E402

try:
    import igl  # type: ignore[import-not-found]
except ImportError:
    igl = None

DATA = Path("/work/shared/data/meshes")
if not DATA.is_dir():
    DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "meshes"


def igl_arap(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, float]:
    t = time.perf_counter()
    area = float(0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum())
    scale = np.sqrt(area)
    vs = np.ascontiguousarray(v / scale)
    fi = np.ascontiguousarray(f, dtype=np.int64)
    bnd = igl.boundary_loop(fi)
    start = igl.harmonic(vs, fi, bnd, igl.map_vertices_to_circle(vs, bnd) / np.sqrt(np.pi), 1)
    data = igl.ARAPData()
    data.max_iter = 100
    data.with_dynamics = True
    igl.arap_precomputation(vs, fi, 2, np.zeros(0, dtype=np.int32), data)
    uv = igl.arap_solve(np.zeros((0, 2)), data, start) * scale
    return uv, time.perf_counter() - t


SLIM_ITERATIONS = 10
REPEATS = 5


def igl_slim(v: np.ndarray, f: np.ndarray, iterations: int = SLIM_ITERATIONS) -> tuple[np.ndarray, float]:
    t = time.perf_counter()
    area = float(0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum())
    scale = np.sqrt(area / np.pi)          # unit circle boundary: the same area as the mesh
    vs = np.asfortranarray(v / scale)
    fi = np.asfortranarray(f, dtype=np.int32)
    bnd = igl.boundary_loop(fi)
    start = np.asfortranarray(igl.harmonic(vs, fi, bnd, igl.map_vertices_to_circle(vs, bnd), 1))
    data = igl.slim_precompute(vs, fi, start, igl.MappingEnergyType.SYMMETRIC_DIRICHLET,
                               np.zeros(0, dtype=np.int32), np.zeros((0, 2)), 0.0)
    uv = np.asarray(igl.slim_solve(data, iterations))[:, :2] * scale
    return uv, time.perf_counter() - t


def _side(name: str, energy, uv: np.ndarray, secs: float) -> tuple[dict, str]:
    d = np.abs(energy.distance_strain(uv)) * 100
    nflip = len(energy.flipped(uv))
    nflip = min(nflip, len(energy.faces) - nflip)                  # libigl may return a mirror image
    row = {"seconds": secs, "dist_mean": float(d.mean()), "dist_max": float(d.max()), "flipped": nflip}
    return row, f"\n{'':20s} {name:11s} {secs:6.2f} s  dist mean {d.mean():7.3f} %  max {d.max():8.3f} %  flips {nflip}"


def main() -> int:
    rows = []
    names = sys.argv[1:]
    for path in sorted(DATA.glob("*.obj")):
        if names and path.stem not in names:
            continue
        m = load_geometry(path)
        times, slim_runs = [], []
        for _ in range(REPEATS):          # ours and libigl SLIM interleaved: the same load for both
            fl = flatten_mesh(m.vertices, m.faces, name=path.name)
            times.append(fl.seconds)
            if igl is not None:
                slim_runs.append(igl_slim(m.vertices, m.faces))
        fl.seconds = statistics.median(times)
        first, last = fl.solve.rows[0], fl.solve.rows[-1]
        st = stretch_report(fl, 0.02)
        row = {"mesh": path.name, "vertices": len(m.vertices), "faces": len(m.faces), "start": fl.start,
               "seconds": fl.seconds, "seconds_all": times, "load_average": os.getloadavg()[0],
               "iterations": last.iteration, "initial": first.as_dict(),
               "final": last.as_dict(), "flipped": last.flipped,
               "edges_over_2pct": st["edges_over"], "edges": st["edges_total"]}
        line = (f"{path.name:20s} {len(m.vertices):6d} v  {fl.seconds:6.2f} s  start {fl.start:18s} "
                f"dist mean {first.dist_mean:7.3f} -> {last.dist_mean:7.3f} %  max {first.dist_max:8.3f} -> "
                f"{last.dist_max:8.3f} %  flips {last.flipped}  >2%: {st['edges_over']}/{st['edges_total']}")
        if igl is not None:
            uv, secs = igl_arap(m.vertices, m.faces)
            row["igl_arap100"], text = _side("igl ARAP100", fl.energy, uv, secs)
            line += text
            secs = statistics.median(r[1] for r in slim_runs)
            row["igl_slim"], text = _side(f"igl SLIM{SLIM_ITERATIONS}", fl.energy, slim_runs[0][0], secs)
            row["igl_slim"]["iterations"] = SLIM_ITERATIONS
            row["igl_slim"]["seconds_all"] = [r[1] for r in slim_runs]
            ratios = [a / b[1] for a, b in zip(times, slim_runs)]
            row["time_ratio_ours_over_slim"] = fl.seconds / secs
            row["time_ratio_paired_median"] = statistics.median(ratios)
            row["mean_no_worse_than_slim"] = last.dist_mean <= row["igl_slim"]["dist_mean"]
            line += text + (f"  time ratio ours/SLIM {fl.seconds / secs:.2f} (paired runs: median "
                            f"{statistics.median(ratios):.2f}, {min(ratios):.2f}-{max(ratios):.2f})")
        rows.append(row)
        print(line, flush=True)
    out = Path(__file__).resolve().parent / "results" / "flatten_meshes.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"libigl": igl is not None, "results": rows}, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
