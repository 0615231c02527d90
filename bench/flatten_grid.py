"""Benchmark: flattening isoparametric grids of sphere and saddle patches (40x40, 200x200).

Prints and writes bench/results/flatten_grid.json: wall time (median of repeats), peak memory (resident
set growth of a fresh process, which includes SuperLU's C allocations, and Python-traced peak),
final distortion (Table-2 figures). With libigl installed (``pip install libigl``, the ``bench``
extra), runs libigl's ARAP (100 iterations, free boundary with dynamic regularisation, harmonic
start: libigl tutorial 503) on the same meshes in the
same run and reports the time ratio and the edge-length errors side by side.
Usage: ``.venv/bin/python bench/flatten_grid.py [SIZE ...]`` (default sizes 40 and 200).

Edge-length error of an edge: |l_2D - l_3D| / l_3D (%), mean and max over all mesh edges - the same
as the report's distance deformation.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cellctl.flatten.energy import Energy  # noqa: E402
from cellctl.flatten.grid_mesh import flatten_grid  # noqa: E402
from cellctl.flatten.shapes import saddle_patch, sphere_patch  # noqa: E402

try:
    import igl  # type: ignore[import-not-found]
except ImportError:  # bench-only dependency
    igl = None

SHAPES = {
    "sphere17": lambda n: sphere_patch(1000.0, np.radians(17), np.radians(17), n, n),
    "sphere60": lambda n: sphere_patch(1000.0, np.radians(60), np.radians(60), n, n),
    "saddle": lambda n: saddle_patch(1000.0, 1000.0, n, n),
}


_RSS_SNIPPET = """
import sys
sys.path.insert(0, {root!r})
from bench.flatten_grid import SHAPES
from cellctl.flatten.grid_mesh import flatten_grid

def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1])

grid = SHAPES[{name!r}]({size})
flatten_grid(SHAPES[{name!r}](8))                 # warm the code paths
with open("/proc/self/clear_refs", "w") as fh:    # reset the peak (VmHWM) to the current RSS
    fh.write("5")
before = status("VmRSS:")
flatten_grid(grid)
print(status("VmHWM:") - before)
"""


def peak_rss_mb(name: str, size: int) -> float:
    """Peak resident-memory growth (MB) while flattening, in a fresh process (Linux /proc: the peak
    is reset just before the run); unlike tracemalloc it includes SuperLU's C allocations."""
    import subprocess

    root = str(Path(__file__).resolve().parents[1])
    code = _RSS_SNIPPET.format(root=root, name=name, size=size)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root)
    return int(out.stdout.strip().splitlines()[-1]) / 1024.0


def edge_error(energy: Energy, x: np.ndarray) -> tuple[float, float]:
    d = np.abs(energy.distance_strain(x)) * 100
    return float(d.mean()), float(d.max())


def flips(energy: Energy, x: np.ndarray) -> int:
    """Folded triangles, allowing for a mirrored layout (libigl may return either orientation)."""
    n = len(energy.flipped(x))
    return min(n, len(energy.faces) - n)


def run_ours(grid, repeats: int) -> dict:
    times = []
    fl = None
    for _ in range(repeats):
        t = time.perf_counter()
        fl = flatten_grid(grid)
        times.append(time.perf_counter() - t)
    tracemalloc.start()
    flatten_grid(grid)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    mean, mx = edge_error(fl.energy, fl.flat)
    last = fl.solve.rows[-1]
    return {"seconds_median": statistics.median(times), "seconds_all": times, "peak_traced_mb": peak / 2**20,
            "iterations": last.iteration, "edge_err_mean_pct": mean, "edge_err_max_pct": mx,
            "angle_mean_pct": last.angle_mean, "angle_max_pct": last.angle_max, "total": last.total,
            "flipped": flips(fl.energy, fl.flat), "initial": fl.solve.rows[0].as_dict()}


def run_igl(grid, energy: Energy, repeats: int) -> dict:
    v3 = np.ascontiguousarray(grid.vertices, dtype=float)
    # libigl works in unit-sized space: scale the mesh to unit area, and the harmonic start's circle
    # to the same area, then scale the answer back to mm (ARAP is scale-preserving)
    area = float(0.5 * np.linalg.norm(np.cross(v3[grid.faces()[:, 1]] - v3[grid.faces()[:, 0]],
                                                v3[grid.faces()[:, 2]] - v3[grid.faces()[:, 0]]), axis=1).sum())
    scale = np.sqrt(area)
    v = np.ascontiguousarray(v3 / scale)
    f = np.ascontiguousarray(grid.faces(), dtype=np.int64)
    times = []
    uv = None
    for _ in range(repeats):
        t = time.perf_counter()
        bnd = igl.boundary_loop(f)
        bnd_uv = igl.map_vertices_to_circle(v, bnd) / np.sqrt(np.pi)
        start = igl.harmonic(v, f, bnd, bnd_uv, 1)
        data = igl.ARAPData()
        data.max_iter = 100
        data.with_dynamics = True  # as libigl tutorial 503 (ARAP parameterisation, free boundary)
        igl.arap_precomputation(v, f, 2, np.zeros(0, dtype=np.int32), data)
        uv = igl.arap_solve(np.zeros((0, 2)), data, start) * scale
        times.append(time.perf_counter() - t)
    mean, mx = edge_error(energy, uv)
    return {"seconds_median": statistics.median(times), "seconds_all": times, "edge_err_mean_pct": mean,
            "edge_err_max_pct": mx, "flipped": flips(energy, uv)}


def main() -> int:
    results = []
    sizes = [int(a) for a in sys.argv[1:]] or [40, 200]
    for size in sizes:
        for name, make in SHAPES.items():
            grid = make(size)
            repeats = 5 if size == 40 else 3
            ours = run_ours(grid, repeats)
            ours["peak_rss_mb"] = peak_rss_mb(name, size)
            row = {"shape": name, "grid": f"{size}x{size}", "ours": ours}
            energy = Energy.build(grid.vertices, grid.faces(), grid.corner_angles())
            if igl is not None:
                row["igl_arap100"] = run_igl(grid, energy, repeats)
                row["time_ratio_ours_over_igl"] = ours["seconds_median"] / row["igl_arap100"]["seconds_median"]
            results.append(row)
            line = (f"{name:9s} {size:3d}x{size:<3d} ours {ours['seconds_median']:7.3f} s  peak RSS {ours['peak_rss_mb']:6.1f} MB "
                    f"(traced {ours['peak_traced_mb']:6.1f})  "
                    f"edge err mean {ours['edge_err_mean_pct']:.4f} % max {ours['edge_err_max_pct']:.4f} %  "
                    f"angle mean {ours['angle_mean_pct']:.4f} %  flips {ours['flipped']}")
            if "igl_arap100" in row:
                g = row["igl_arap100"]
                line += (f"\n{'':13s} igl ARAP100 {g['seconds_median']:7.3f} s  edge err mean {g['edge_err_mean_pct']:.4f} % "
                         f"max {g['edge_err_max_pct']:.4f} %  flips {g['flipped']}  time ratio ours/igl "
                         f"{row['time_ratio_ours_over_igl']:.2f}")
            print(line, flush=True)
    out = Path(__file__).resolve().parent / "results" / "flatten_grid.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"libigl": igl is not None, "results": results}, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
