"""Any disk-topology mesh: free-boundary start + energy, no folds; bad meshes rejected clearly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from cellctl.errors import GeometryError
from cellctl.flatten.energy import signed_areas
from cellctl.flatten.flattening import summary
from cellctl.flatten.freeboundary import arap, lscm, tutte
from cellctl.flatten.grid_mesh import flatten_mesh
from cellctl.flatten.meshio import load_geometry
from cellctl.flatten.shapes import cone_patch, cylinder_patch
from cellctl.flatten.stretch_limit import stretch_report
from cellctl.flatten.topology import check_disk

from .remeasure import edge_strain_pct, flipped_triangles


@pytest.mark.parametrize("name", ["bff_hemisphere.obj", "bff_spothead.obj"])
def test_real_meshes_flatten_without_folds(mesh_dir: Path, name: str) -> None:
    m = load_geometry(mesh_dir / name)
    fl = flatten_mesh(m.vertices, m.faces)
    assert len(fl.flat) == len(m.vertices)
    assert flipped_triangles(fl.flat, m.faces) == 0                # zero flipped triangles, re-measured
    assert all(r.flipped == 0 for r in fl.solve.rows)
    first, last = fl.solve.rows[0], fl.solve.rows[-1]
    assert last.total <= first.total                               # never worse than the start
    # the strain re-measured from the input mesh's vertices and the layout, edge by edge
    strain = edge_strain_pct(m.vertices, fl.flat, m.faces)
    assert (last.dist_mean, last.dist_max) == pytest.approx((strain.mean(), strain.max()), rel=1e-9)
    # strongly curved: far from isometric, and the report says so where a 2 % material would fail
    st = stretch_report(fl, 0.02)
    assert st["exceeded"] and st["edges_over"] == int((strain > 2.0).sum()) > 0
    assert st["worst"][0]["excess_pct"] == pytest.approx(abs(st["worst"][0]["strain_pct"]) - 2.0)
    assert st["max_strain_pct"] == pytest.approx(strain.max())


def test_tutte_start_is_fold_free_on_a_curved_mesh(mesh_dir: Path) -> None:
    m = load_geometry(mesh_dir / "bff_hemisphere.obj")
    b = check_disk(m.vertices, m.faces)
    x = tutte(m.vertices, m.faces, b)
    assert np.all(signed_areas(x, m.faces) > 0)
    # boundary on a circle (algebraic circle fit: x^2 + y^2 = 2 c.x + k)
    p = x[b]
    sol = np.linalg.lstsq(np.column_stack([2 * p, np.ones(len(p))]), (p ** 2).sum(1), rcond=None)[0]
    r = np.linalg.norm(p - sol[:2], axis=1)
    assert np.ptp(r) < 1e-9 * r.mean()


@pytest.mark.parametrize("make", [lambda: cylinder_patch(300.0, 1.5, 400.0, 25, 20),
                                  lambda: cone_patch(np.radians(30), 200.0, 400.0, np.pi / 3, 25, 20)])
def test_developable_mesh_general_path_is_exact(make) -> None:
    g = make()
    v, f = g.vertices, g.faces()
    b = check_disk(v, f)
    assert len(b) == 2 * (25 - 1) + 2 * (20 - 1)
    fl = flatten_mesh(v, f)
    assert np.abs(fl.energy.distance_strain(fl.flat)).max() < 1e-6
    # the ARAP step alone is already close to isometric from LSCM
    x = arap(v, f, lscm(v, f, b))
    assert np.abs(fl.energy.distance_strain(x)).max() < 1e-6
    s = summary(fl)
    assert abs(s["area_change_pct"]) < 1e-4


def _grid_mesh(n: int = 6) -> tuple[np.ndarray, np.ndarray]:
    g = cylinder_patch(100.0, 1.0, 50.0, n, n)
    return g.vertices.copy(), g.faces().copy()


def test_hole_is_rejected() -> None:
    v, f = _grid_mesh(7)
    # remove the two triangles of an interior quad -> a hole (second boundary loop)
    q = 3 * 6 + 3
    keep = np.ones(len(f), bool)
    keep[[q, 36 + q]] = False
    with pytest.raises(GeometryError, match="boundary loops"):
        check_disk(v, f[keep])


def test_two_components_rejected() -> None:
    v, f = _grid_mesh()
    v2 = np.vstack([v, v + [0, 0, 500.0]])
    f2 = np.vstack([f, f + len(v)])
    with pytest.raises(GeometryError, match="2 separate pieces"):
        check_disk(v2, f2)


def test_non_manifold_edge_rejected() -> None:
    v, f = _grid_mesh()
    a, b = f[10, 1], f[10, 2]                             # an interior edge (shared by two triangles)
    assert sum(1 for t in f.tolist() if a in t and b in t) == 2
    v2 = np.vstack([v, [[0.0, 0.0, 200.0]]])
    f2 = np.vstack([f, [[b, a, len(v)]]])                 # a third triangle on that edge
    with pytest.raises(GeometryError, match="non-manifold edge"):
        check_disk(v2, f2)


def test_degenerate_triangle_rejected() -> None:
    v, f = _grid_mesh()
    v[f[5, 2]] = (v[f[5, 0]] + v[f[5, 1]]) / 2              # collapse a triangle onto its edge
    with pytest.raises(GeometryError, match="degenerate triangle"):
        check_disk(v, f)


def test_closed_surface_needs_a_cut() -> None:
    sphere = trimesh.creation.icosphere(2, 100.0)
    with pytest.raises(GeometryError, match="closed surface"):
        flatten_mesh(sphere.vertices, sphere.faces)


def test_inconsistent_orientation_rejected() -> None:
    v, f = _grid_mesh()
    f[3] = f[3][[0, 2, 1]]
    with pytest.raises(GeometryError, match="oriented"):
        check_disk(v, f)


def test_principal_strain_of_the_distortion_map() -> None:
    from cellctl.flatten.distortion_map import principal_strain, render_png

    g = cylinder_patch(300.0, 1.5, 400.0, 12, 10)
    fl = flatten_mesh(g.vertices, g.faces())
    assert np.abs(principal_strain(fl.vertices, fl.faces, fl.flat)).max() < 1e-6
    stretched = fl.flat * [1.02, 1.0]                          # 2 % stretch along x only
    s = principal_strain(fl.vertices, fl.faces, stretched)
    assert np.allclose(s, 0.02, atol=1e-9)
    squeezed = fl.flat * [1.0, 0.97]
    assert np.allclose(principal_strain(fl.vertices, fl.faces, squeezed), -0.03, atol=1e-9)
    png = render_png(fl.vertices, fl.faces, stretched, size_px=300)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_fold_free_arap_option_keeps_every_triangle(mesh_dir: Path) -> None:
    m = load_geometry(mesh_dir / "bff_spothead.obj")
    b = check_disk(m.vertices, m.faces)
    x = arap(m.vertices, m.faces, lscm(m.vertices, m.faces, b), iterations=10, fold_free=True)
    assert np.all(signed_areas(x, m.faces) > 0)


def test_non_manifold_vertex_rejected() -> None:
    # two triangles touching at one vertex only (a bow tie)
    v = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [-10, 0, 0], [0, -10, 0]], float)
    f = np.array([[0, 1, 2], [0, 3, 4]])
    with pytest.raises(GeometryError, match="non-manifold vertex 0"):
        check_disk(v, f)
