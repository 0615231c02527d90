"""The energy's analytic Jacobian against finite differences; residual definitions."""

from __future__ import annotations

import numpy as np
import pytest

from cellctl.flatten.develop import develop_grid
from cellctl.flatten.energy import Energy, signed_angle_2d
from cellctl.flatten.shapes import saddle_patch, sphere_patch


def _fd_jacobian(energy: Energy, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    flat = x.ravel()
    cols = []
    for k in range(len(flat)):
        xp, xm = flat.copy(), flat.copy()
        xp[k] += h
        xm[k] -= h
        cols.append((energy.residuals(xp.reshape(-1, 2)) - energy.residuals(xm.reshape(-1, 2))) / (2 * h))
    return np.array(cols).T


def test_grid_jacobian_matches_finite_differences() -> None:
    g = sphere_patch(1000.0, np.radians(30), np.radians(20), 6, 5)
    e = Energy.build(g.vertices, g.faces(), g.corner_angles(), w_dist=1.3, w_angle=0.7,
                     turns=g.curve_turns(), normals=g.normals().reshape(-1, 3), w_turn=0.9)
    assert len(e.turns) == (6 - 2) * 5 + 6 * (5 - 2)
    rng = np.random.default_rng(0)
    x = develop_grid(g) + rng.normal(0, 2.0, (g.vertices.shape[0], 2))   # away from the optimum
    j = e.jacobian(x).toarray()
    fd = _fd_jacobian(e, x)
    assert j.shape == fd.shape == (e.n_residuals, 2 * len(x))
    assert np.max(np.abs(j - fd)) < 1e-6 * max(1.0, np.abs(fd).max())
    assert np.abs(j).max() > 1e-4          # not trivially zero


@pytest.mark.parametrize("log_strain", [False, True])
def test_triangle_corner_jacobian_matches_finite_differences(log_strain: bool) -> None:
    g = saddle_patch(400.0, 1000.0, 5, 5)
    e = Energy.build(g.vertices, g.faces(), log_strain=log_strain)   # general-mesh form: triangle corners
    assert len(e.triples) == 3 * len(g.faces())
    rng = np.random.default_rng(1)
    x = develop_grid(g) + rng.normal(0, 1.0, (25, 2))
    assert np.max(np.abs(e.jacobian(x).toarray() - _fd_jacobian(e, x))) < 1e-6


def test_residuals_are_relative_length_and_angle_errors() -> None:
    v = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0]], float)
    f = np.array([[0, 1, 2]])
    e = Energy.build(v, f, w_dist=1.0, w_angle=1.0)
    x = np.array([[0, 0], [11, 0], [0, 10]], float)             # edge 0-1 stretched 10 %
    strain = dict(zip(map(tuple, e.edges.tolist()), e.distance_strain(x)))
    assert np.isclose(strain[(0, 1)], 0.1)
    assert np.isclose(strain[(0, 2)], 0.0)
    mirrored = x * [-1, 1]                                         # a folded (mirrored) triangle
    assert len(e.flipped(mirrored)) == 1 and len(e.flipped(x)) == 0
    ang = signed_angle_2d(mirrored, e.triples)
    assert np.all(ang < 0)                                         # folds give large, not small, residuals
    assert np.all(np.abs(e.angle_error(mirrored)) > 1.0)


def test_log_strain_is_relative_strain_to_first_order() -> None:
    v = np.array([[0, 0, 0], [100, 0, 0], [0, 100, 0]], float)
    f = np.array([[0, 1, 2]])
    rel = Energy.build(v, f, w_angle=0.0)
    log = Energy.build(v, f, w_angle=0.0, log_strain=True)
    x = np.array([[0, 0], [100.01, 0], [0, 100]], float)
    assert np.allclose(log.residuals(x), rel.residuals(x), atol=1e-8)
    squashed = np.array([[0, 0], [1.0, 0], [0, 100]], float)    # edge 0-1 collapsed to 1 %
    assert log.residuals(squashed)[0] ** 2 > 20 * rel.residuals(squashed)[0] ** 2


def test_curve_turning_targets_are_the_geodesic_curvature() -> None:
    # on a sphere, circles of latitude have geodesic curvature tan(lat)/R; the equator none
    g = sphere_patch(1000.0, np.radians(40), np.radians(40), 21, 21)
    e = Energy.build(g.vertices, g.faces(), g.corner_angles(), turns=g.curve_turns(),
                     normals=g.normals().reshape(-1, 3), w_turn=1.0)
    u_turns = e.turn_targets[: 19 * 21].reshape(19, 21)             # u-curves: constant latitude
    lat = np.linspace(-np.radians(20), np.radians(20), 21)
    ds = 1000.0 * np.cos(lat) * np.radians(2.0)                    # arc between nodes, mm
    expected = np.tan(lat) / 1000.0 * ds                            # turning = kappa_g * ds (rad)
    assert np.allclose(u_turns.mean(0)[1:-1], expected[1:-1], atol=2e-6)   # (edge rows: one-sided normals)
    assert abs(u_turns[:, 10]).max() < 1e-9                         # the equator is a geodesic
