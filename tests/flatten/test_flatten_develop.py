"""Ground truth for the development and the energy: developable surfaces, the analytic cone sector,
the sphere patch targets of the issue, and the Table-2 report."""

from __future__ import annotations

import numpy as np
import pytest

from cellctl.flatten.develop import _rigid_fit, develop_curve, develop_grid
from cellctl.flatten.energy import Energy
from cellctl.flatten.flattening import summary
from cellctl.flatten.grid_mesh import flatten_grid
from cellctl.flatten.shapes import cone_patch, cone_sector, cylinder_patch, sphere_patch

from .remeasure import edge_strain_pct, flipped_triangles


def test_helix_on_cylinder_develops_to_a_straight_line() -> None:
    # a helix is a geodesic of the cylinder: zero geodesic curvature -> a straight planar line
    r, pitch = 100.0, 50.0
    t = np.linspace(0, 2.0, 40)
    p = np.stack([r * np.cos(t), r * np.sin(t), pitch * t], 1)
    n = np.stack([np.cos(t), np.sin(t), 0 * t], 1)
    q = develop_curve(p, n)
    chord3 = np.linalg.norm(np.diff(p, axis=0), axis=1)
    assert np.allclose(np.linalg.norm(np.diff(q, axis=0), axis=1), chord3, rtol=1e-12)
    assert np.abs(q[:, 1]).max() < 1e-9 * np.abs(q[:, 0]).max()


def test_plane_circle_keeps_its_curvature() -> None:
    # a circle in a plane has geodesic curvature 1/r: the development is the same circle
    t = np.linspace(0, np.pi, 30)
    p = np.stack([50 * np.cos(t), 50 * np.sin(t), 0 * t], 1)
    q = develop_curve(p, np.tile([0, 0, 1.0], (30, 1)))
    fit = _rigid_fit(q, p[:, :2])
    assert np.abs(fit - p[:, :2]).max() < 1e-9


def test_cylinder_patch_flattens_without_distortion() -> None:
    g = cylinder_patch(300.0, 1.5, 400.0, 40, 40)
    fl = flatten_grid(g)
    strain = np.abs(fl.energy.distance_strain(fl.flat))
    assert strain.max() < 1e-6
    # the development of the cylinder is the rectangle: arc length x axial length
    size = np.sort(summary(fl)["size_mm"])
    arc_chords = 2 * 300.0 * np.sin(1.5 / 39 / 2) * 39           # the polygonal arc of the mesh
    assert np.allclose(size, np.sort([arc_chords, 400.0]), atol=1e-6)


def test_cone_patch_equals_its_analytic_sector() -> None:
    args = (np.radians(30), 200.0, 400.0, np.pi / 3, 40, 40)
    g = cone_patch(*args)
    e = Energy.build(g.vertices, g.faces(), g.corner_angles())
    x0 = develop_grid(g)
    assert np.abs(e.distance_strain(x0)).max() < 1e-4             # the strip development alone is close
    fl = flatten_grid(g)
    assert np.abs(fl.energy.distance_strain(fl.flat)).max() < 1e-6
    assert np.abs(fl.energy.angle_error(fl.flat)).max() < 1e-6
    sector = cone_sector(*args)
    dev = np.linalg.norm(_rigid_fit(fl.flat, sector) - sector, axis=1)
    assert dev.max() < 0.01                                        # mm
    # and the vertices sit at their slant distances from the developed apex
    s = np.linalg.norm(g.vertices, axis=1)
    fit = _rigid_fit(fl.flat, sector)
    assert np.abs(np.linalg.norm(fit, axis=1) - s).max() < 0.01


def test_sphere_17deg_patch_meets_the_distortion_targets() -> None:
    g = sphere_patch(1000.0, np.radians(17), np.radians(17), 40, 40)
    fl = flatten_grid(g, angle_weight=0.05)                         # the operator's distance-first weight
    first, last = fl.solve.rows[0], fl.solve.rows[-1]
    strain = edge_strain_pct(g.vertices, fl.flat, fl.faces)        # re-measured against the analytic sphere
    assert strain.mean() <= 0.08 and strain.max() <= 0.4           # %
    assert (last.dist_mean, last.dist_max) == pytest.approx((strain.mean(), strain.max()), rel=1e-9)
    assert last.dist_mean < first.dist_mean and last.dist_max < first.dist_max
    assert all(r.flipped == 0 for r in fl.solve.rows)
    assert flipped_triangles(fl.flat, fl.faces) == 0
    # the polyhedral area approximates the analytic patch area R^2 * dlon * (sin(lat1) - sin(lat0))
    a = np.radians(17)
    analytic = 1000.0 ** 2 * a * 2 * np.sin(a / 2)
    s = summary(fl)
    assert abs(s["area_3d_mm2"] - analytic) / analytic < 2e-4
    assert abs(s["area_flat_mm2"] - analytic) / analytic < 1e-3
    # Table-2 bookkeeping: total is the two means added
    assert np.isclose(last.total, last.dist_mean + last.angle_mean)


def test_doubly_curved_patch_cannot_reach_zero() -> None:
    g = sphere_patch(1000.0, np.radians(60), np.radians(60), 20, 20)
    fl = flatten_grid(g)
    assert edge_strain_pct(g.vertices, fl.flat, fl.faces).mean() > 0.5   # %: a sphere is not developable
    assert flipped_triangles(fl.flat, fl.faces) == 0
