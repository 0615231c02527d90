"""End to end from real reconstruction output: a developable part measured by photogrammetry.

``recon_cylinder_points.ply`` is what `cellctl reconstruct` wrote for the simulator's cylinder scene
(radius 160 mm, axis along x at z = -40 mm, dots every 50 mm, plate dots included): its pattern must
reproduce the true cylinder's geodesic distances between the measured dots.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cellctl.flatten.bspline import fit_bspline
from cellctl.flatten.meshio import load_geometry
from cellctl.flatten.surface import drop_plate_points
from cellctl.flatten.surface_pattern import _map_uv, flatten_surface

from .remeasure import edge_strain_pct, flipped_triangles

RADIUS = 160.0   # mm, simulators/camera/scenes.py cylinder()


def test_photogrammetric_cylinder_develops_to_its_true_geodesics(mesh_dir: Path) -> None:
    cloud = load_geometry(mesh_dir / "recon_cylinder_points.ply")
    pts, dropped = drop_plate_points(cloud.vertices, 0.5)
    assert dropped >= 10 and len(pts) >= 30
    shape = (40, 40)
    fl = flatten_surface(pts, None, shape)
    surf = fit_bspline(pts)                                        # the same fit as inside the pipeline
    grid, u, w = surf.sample_grid(*shape)
    # re-measured: the developed grid against the fitted surface's 3D grid, edge by edge
    strain = edge_strain_pct(grid.vertices, fl.flat, fl.faces)
    assert strain.mean() < 0.02 and strain.max() < 0.2 and flipped_triangles(fl.flat, fl.faces) == 0  # %
    flat = _map_uv(surf.frame.to_plane(pts)[:, :2], u, w, fl.flat.reshape(shape[0], shape[1], 2))
    ok = np.abs(pts[:, 1]) < 110                                    # away from the part's cut edge
    p, q = pts[ok], flat[ok]
    s = RADIUS * np.arcsin(p[:, 1] / RADIUS)                        # arc length around the axis
    i, j = np.triu_indices(len(p), 1)
    geodesic = np.hypot(p[i, 0] - p[j, 0], s[i] - s[j])
    developed = np.linalg.norm(q[i] - q[j], axis=1)
    err = np.abs(developed - geodesic)
    assert geodesic.max() > 250                                     # spans the part
    assert err.max() < 0.4 and np.median(err) < 0.05                # mm (measured 0.30 / 0.019)


def test_photogrammetric_saddle_pattern_keeps_the_true_area(mesh_dir: Path) -> None:
    # the simulator's saddle z = 90 + 40 (x^2 - y^2) / 150^2 mm; its dots cover x, y in [-125, 125]
    cloud = load_geometry(mesh_dir / "recon_saddle_points.ply")
    pts, dropped = drop_plate_points(cloud.vertices, 0.5)
    assert (len(pts), dropped) == (36, 28)
    fl = flatten_surface(pts, None, (40, 40))
    assert flipped_triangles(fl.flat, fl.faces) == 0
    grid, _, _ = fit_bspline(pts).sample_grid(40, 40)
    assert edge_strain_pct(grid.vertices, fl.flat, fl.faces).mean() < fl.solve.rows[0].dist_mean
    c = 40.0 / 150.0 ** 2
    g = np.linspace(-125, 125, 1001)
    x, y = np.meshgrid(g, g)
    true_area = np.trapezoid(np.trapezoid(np.sqrt(1 + (2 * c * x) ** 2 + (2 * c * y) ** 2), g, axis=1), g)
    o = fl.outline
    enclosed = 0.5 * abs(np.dot(o[:, 0], np.roll(o[:, 1], -1)) - np.dot(o[:, 1], np.roll(o[:, 0], -1)))
    assert abs(enclosed - true_area) / true_area < 0.002              # measured 0.03 %
