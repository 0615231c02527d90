"""Surface model: Delaunay over the parameter plane, outline from the outer points, smoothing, B-spline grid."""

from __future__ import annotations

import numpy as np
import pytest

from cellctl.errors import GeometryError
from cellctl.flatten.bspline import fit_bspline
from cellctl.flatten.flattening import summary
from cellctl.flatten.surface import delaunay_mesh, smooth_mesh
from cellctl.flatten.surface_pattern import flatten_surface
from cellctl.flatten.topology import check_disk

R = 1000.0


def _sphere_err(p: np.ndarray) -> np.ndarray:
    return np.linalg.norm(p - [0, 0, -R], axis=1) - R


def test_delaunay_mesh_is_a_disk_following_a_concave_outline(cap_points: np.ndarray) -> None:
    # cut an L-shape out of the square: the mesh must not bridge the notch (convex hull)
    keep = ~((cap_points[:, 0] > 20) & (cap_points[:, 1] > 20))
    v, f, _ = delaunay_mesh(cap_points[keep])
    check_disk(v, f)
    centroids = v[f].mean(1)
    assert not np.any((centroids[:, 0] > 40) & (centroids[:, 1] > 40))
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum()
    assert area == pytest.approx(400 * 400 - 180 * 180, rel=0.05)


def test_taubin_smoothing_reduces_measurement_noise(cap_points: np.ndarray) -> None:
    rng = np.random.default_rng(5)
    noisy = cap_points.copy()
    noisy[:, 2] += rng.normal(0, 0.5, len(noisy))              # 0.5 mm noise along z
    v, f, _ = delaunay_mesh(noisy)
    smooth = smooth_mesh(v, f, "taubin", 10)
    inner = np.all(np.abs(v[:, :2]) < 150, axis=1)
    before = np.sqrt(np.mean(_sphere_err(v[inner]) ** 2))
    after = np.sqrt(np.mean(_sphere_err(smooth[inner]) ** 2))
    assert after < 0.6 * before
    lap = smooth_mesh(v, f, "laplacian", 5)
    # Laplacian smoothing removes the noise too but shrinks the surface (a bias Taubin avoids)
    assert np.std(_sphere_err(lap[inner])) < 0.8 * np.std(_sphere_err(v[inner]))
    assert abs(np.mean(_sphere_err(lap[inner]))) > abs(np.mean(_sphere_err(smooth[inner])))
    with pytest.raises(GeometryError, match="unknown smoothing"):
        smooth_mesh(v, f, "gaussian")


def test_bspline_grid_nodes_lie_on_the_surface(cap_points: np.ndarray) -> None:
    surf = fit_bspline(cap_points)
    assert surf.rms < 0.05
    grid, u, v = surf.sample_grid(30, 20)
    assert grid.shape == (30, 20)
    nodes = grid.nodes[2:-2, 2:-2].reshape(-1, 3)              # away from the rectangle's corners
    assert np.abs(_sphere_err(nodes)).max() < 0.1              # mm
    # nodes on a u-curve share their v parameter (isoparametric)
    uvh = surf.frame.to_plane(grid.nodes[:, 7])
    assert np.ptp(uvh[:, 1]) < 1e-9


def test_too_few_points_is_a_clear_error() -> None:
    with pytest.raises(GeometryError, match="too few points"):
        fit_bspline(np.random.default_rng(0).normal(size=(5, 3)))
    with pytest.raises(GeometryError, match="too few points"):
        delaunay_mesh(np.random.default_rng(0).normal(size=(8, 3)))


def test_points_to_pattern_keeps_the_cap_area(cap_points: np.ndarray) -> None:
    fl = flatten_surface(cap_points, None, (30, 30))
    s = summary(fl)
    assert s["flipped_triangles"] == 0
    assert abs(s["area_change_pct"]) < 0.1
    # the outline (the data's boundary mapped through the developed grid) encloses the data's own area
    v, f, _ = delaunay_mesh(cap_points)
    data_area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum()
    o = fl.outline
    enclosed = 0.5 * abs(np.dot(o[:, 0], np.roll(o[:, 1], -1)) - np.dot(o[:, 1], np.roll(o[:, 0], -1)))
    assert enclosed == pytest.approx(data_area, rel=0.005)
    assert enclosed < s["area_flat_mm2"]                       # the grid rectangle covers the data


def test_bspline_size_chosen_by_cross_validation() -> None:
    g = np.linspace(-200, 200, 30)
    xx, yy = np.meshgrid(g, g)
    wavy = np.column_stack([xx.ravel(), yy.ravel(), 20 * np.sin(xx.ravel() / 40) * np.cos(yy.ravel() / 40)])
    surf = fit_bspline(wavy)
    assert surf.coef.shape[0] > 8 and surf.rms < 0.2            # needs many control points
    assert fit_bspline(wavy, n_coef=(4, 4)).rms > 5.0             # a 4x4 patch cannot follow it
    gq = np.linspace(-100, 100, 6)
    qx, qy = np.meshgrid(gq, gq)
    quad = np.column_stack([qx.ravel(), qy.ravel(), (qx.ravel() ** 2 - qy.ravel() ** 2) / 400])
    sq = fit_bspline(quad)                                         # sparse exact quadratic: 4x4 holds it
    assert sq.coef.shape == (4, 4) and sq.rms < 0.01
