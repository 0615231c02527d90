"""The energy step never makes the pattern worse (issue 12): the Table-2 total of the final layout is at
most the initial development's on every surface, and on doubly curved isoparametric grids (the seed
paper's kind of surface) both the mean distance and the mean angular distortion drop.

The figures are recomputed here from the 3D and flat vertices alone (edges from the faces, angles from
the grid's quads or the triangles' corners), not taken from the solver's distortion rows.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cellctl.cli import main
from cellctl.flatten.bspline import fit_bspline
from cellctl.flatten.develop import develop_grid
from cellctl.flatten.grid_mesh import flatten_mesh
from cellctl.flatten.meshio import load_geometry
from cellctl.flatten.surface import drop_plate_points
from cellctl.flatten.surface_pattern import flatten_surface
from simulators.camera.scenes import sculpture


def _edges(faces: np.ndarray) -> np.ndarray:
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def _angle(p: np.ndarray, o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    u, v = p[a] - p[o], p[b] - p[o]
    cos = np.einsum("ij,ij->i", u, v) / (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1))
    return np.arccos(np.clip(cos, -1, 1))


def measured(v3: np.ndarray, faces: np.ndarray, flat: np.ndarray, grid: tuple[int, int] | None) -> tuple[float, float]:
    """(mean distance deformation %, mean angular distortion %) of the layout, from the vertices."""
    e = _edges(faces)
    l3 = np.linalg.norm(v3[e[:, 0]] - v3[e[:, 1]], axis=1)
    l2 = np.linalg.norm(flat[e[:, 0]] - flat[e[:, 1]], axis=1)
    dist = np.abs(l2 / l3 - 1).mean() * 100
    if grid is None:                                   # every triangle corner
        corners = np.concatenate([faces, faces[:, [1, 2, 0]], faces[:, [2, 0, 1]]])
    else:                                              # the u/v curves' angle at every quad corner
        nu, nv = grid
        i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
        q = np.stack([i * nv + j, (i + 1) * nv + j, (i + 1) * nv + j + 1, i * nv + j + 1], -1).reshape(-1, 4)
        corners = np.concatenate([q[:, [k, (k + 1) % 4, (k + 3) % 4]] for k in range(4)])
    o, a, b = corners.T
    a3 = _angle(v3, o, a, b)
    f3 = np.column_stack([flat, np.zeros(len(flat))])
    a2 = _angle(f3, o, a, b)
    ua, ub = flat[a] - flat[o], flat[b] - flat[o]
    cross = ua[:, 0] * ub[:, 1] - ua[:, 1] * ub[:, 0]
    a2 = np.where(cross >= 0, a2, -a2)                 # counter-clockwise positive: a fold counts fully
    return float(dist), float((np.abs(a2 - a3) / a3).mean() * 100)


def _check_grid(fl, both: bool = True) -> None:
    flat0 = fl.solve.rows[0]
    d1, a1 = measured(fl.vertices, fl.faces, fl.flat, fl.grid_shape)
    assert d1 + a1 <= flat0.total + 1e-9
    if both:
        assert d1 < flat0.dist_mean and a1 < flat0.angle_mean
    assert fl.weights["mode"] == "auto" and fl.weights["angle"] > 0


def test_demo_saddle_both_terms_drop(mesh_dir: Path) -> None:
    # the demo's reconstructed saddle: the points `cellctl reconstruct` wrote for the simulator's scene
    cloud = load_geometry(mesh_dir / "recon_saddle_points.ply")
    pts, _ = drop_plate_points(cloud.vertices, 0.5)
    fl = flatten_surface(pts, None, (40, 40))
    # the start itself, re-measured: the development before any energy step
    grid = fit_bspline(pts).sample_grid(40, 40)[0]
    d0, a0 = measured(grid.vertices, grid.faces(), develop_grid(grid, grid.normals()), (40, 40))
    assert d0 == pytest.approx(fl.solve.rows[0].dist_mean) and a0 == pytest.approx(fl.solve.rows[0].angle_mean)
    _check_grid(fl)
    d1, a1 = measured(fl.vertices, fl.faces, fl.flat, (40, 40))
    assert d1 < 0.9 * d0 and a1 < 0.9 * a0            # measured 1.14 -> 0.857 %, 0.149 -> 0.096 %


def test_sculpture_both_terms_drop() -> None:
    s = sculpture()                                    # the simulator's seed-like shell, sampled exactly
    u, w = np.meshgrid(np.linspace(0, 1, 25), np.linspace(0, 1, 25))
    x, y = s.xy(u.ravel(), w.ravel())
    fl = flatten_surface(s.point(x, y), None, (30, 30))
    _check_grid(fl)


@pytest.mark.parametrize("name", ["bff_hemisphere.obj", "bff_spothead.obj"])
def test_shared_meshes_never_worse(mesh_dir: Path, name: str) -> None:
    m = load_geometry(mesh_dir / name)
    fl = flatten_mesh(m.vertices, m.faces)
    first = fl.solve.rows[0]
    d1, a1 = measured(m.vertices, m.faces, fl.flat, None)
    assert d1 + a1 <= first.total + 1e-9
    assert d1 < first.dist_mean                        # the distance deformation still improves
    assert fl.weights["mode"] == "auto"


def test_operator_weight_overrides_and_report_lists_the_weights(tmp_path: Path, mesh_dir: Path) -> None:
    src = mesh_dir / "recon_saddle_points.ply"
    reports = {}
    for tag, extra in (("auto", []), ("operator", ["--angle-weight", "0.05"])):
        rep = tmp_path / f"{tag}.json"
        assert main(["flatten", str(src), "-o", str(tmp_path / f"{tag}.dxf"), "--report", str(rep), *extra]) == 0
        reports[tag] = json.loads(rep.read_text())
    auto, op = reports["auto"], reports["operator"]
    assert auto["weights"]["mode"] == "auto" and auto["weights"]["angle"] > 1
    assert auto["final"]["total"] <= auto["iterations"][0]["total"]
    assert op["weights"] == {"distance": 1.0, "angle": 0.05, "mode": "operator (--angle-weight)"}
    assert all(r["w_angle"] == 0.05 for r in op["iterations"])
    # the distance-first weight the operator chose trades angle for distance: the total rises (issue 12)
    assert op["final"]["dist_mean"] < auto["final"]["dist_mean"]
    assert op["final"]["total"] > op["iterations"][0]["total"]
