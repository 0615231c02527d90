"""The best-fit quadric (the prior of the surface continued beyond the data) against analytic surfaces."""

from __future__ import annotations

import numpy as np
import pytest

from cellctl.flatten.quadric import fit_quadric, quadric_heights
from cellctl.flatten.surface import PlaneFrame
from simulators.camera.scenes import make_scene
from simulators.camera.truth_geometry import surface_distance

TOP = PlaneFrame(np.zeros(3), np.eye(3))        # heights = z


def _samples(name: str, noise: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    scene = make_scene(name)
    u, v = np.random.default_rng(seed).uniform(0.02, 0.98, (2, 800))
    x, y = scene.xy(u, v)
    return scene.point(x, y) + np.random.default_rng(seed + 1).normal(0, noise, (len(x), 3)), x, y


@pytest.mark.parametrize("name", ["cylinder", "cone", "sphere", "saddle"])
def test_quadric_through_exact_points_is_the_surface(name: str) -> None:
    """Points on a quadric (the saddle is a hyperbolic paraboloid): the fit is that quadric, so the
    heights it gives anywhere on the part (here at fresh points) are the true ones."""
    scene = make_scene(name)
    pts, _, _ = _samples(name, 0.0)
    quad = fit_quadric(pts)
    _, x, y = _samples(name, 0.0, seed=7)
    h, ok = quadric_heights(quad, TOP, x, y, scene.f(x, y) + 0.5, max_offset=2.0)
    assert ok.all()
    assert np.abs(h - scene.f(x, y)).max() < 1e-6


def test_quadric_of_noisy_cylinder_points() -> None:
    """0.01 mm noise: the quadric stays within a few hundredths of the true cylinder, steep sides too."""
    pts, _, _ = _samples("cylinder", 0.01)
    quad = fit_quadric(pts)
    scene = make_scene("cylinder")
    _, x, y = _samples("cylinder", 0.0, seed=7)
    h, ok = quadric_heights(quad, TOP, x, y, scene.f(x, y), max_offset=2.0)
    d = surface_distance(scene, np.column_stack([x, y, h]))
    assert ok.all() and np.abs(d).max() < 0.01


def test_no_height_beyond_the_silhouette() -> None:
    """Over the cylinder's axis plane beyond its radius the vertical line misses it: flagged, and the
    given guess returned; so is a root farther than ``max_offset`` from the guess."""
    pts, _, _ = _samples("cylinder", 0.0)
    quad = fit_quadric(pts)
    y = np.array([0.0, 150.0, 200.0])              # radius 160 mm
    h, ok = quadric_heights(quad, TOP, np.zeros(3), y, np.full(3, 50.0), max_offset=200.0)
    assert ok.tolist() == [True, True, False] and h[2] == 50.0
    r = make_scene("cylinder").f(np.zeros(2), y[:2])
    assert np.allclose(h[:2], r, atol=1e-6)
    _, ok_near = quadric_heights(quad, TOP, np.zeros(1), np.zeros(1), np.array([0.0]), max_offset=5.0)
    assert not ok_near[0]                           # the top is 120 mm above the guess
