"""The bundle adjustment converges to ground truth on small synthetic problems."""

from __future__ import annotations

import numpy as np
import pytest

from cellctl.errors import GeometryError
from cellctl.photogrammetry.ba import BAOptions, BAProblem, solve
from cellctl.photogrammetry.precision import point_precision
from cellctl.photogrammetry.projection import BrownModel


def perturbed(scene, rng, rot=0.01, trans=5.0, pt=3.0):
    cams = scene.cams + np.hstack([rng.normal(0, rot, (len(scene.cams), 3)),
                                   rng.normal(0, trans, (len(scene.cams), 3))])
    pts = scene.points + rng.normal(0, pt, scene.points.shape)
    return cams, pts


def control_problem(scene, rng, n_control=8, **kw) -> BAProblem:
    cams, pts = perturbed(scene, rng)
    fixed = np.zeros(len(pts), bool)
    fixed[:n_control] = True
    pts[fixed] = scene.points[fixed]
    return BAProblem(BrownModel(), cams, pts, scene.obs_cam, scene.obs_pt, scene.uv,
                     intrinsics=scene.intrinsics, fixed_points=fixed, **kw)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_converges_to_truth_with_control_points(seed, make_scene):
    scene = make_scene(seed=seed, noise_px=0.2)
    rng = np.random.default_rng(100 + seed)
    prob = control_problem(scene, rng)
    start_err = np.abs(prob.points - scene.points).max()
    res = solve(prob)
    assert res.termination in ("function_tolerance", "parameter_tolerance", "gradient_tolerance")
    rms = np.sqrt(np.mean(res.residuals ** 2))
    assert 0.15 < rms < 0.25  # the injected noise is 0.2 px per coordinate
    err = np.linalg.norm(res.points - scene.points, axis=1)
    assert err.max() < 0.25 * start_err and err.mean() < 0.1  # mm
    assert res.final_cost < 0.01 * res.initial_cost
    # the covariance predicts the actual error: normalised errors have unit RMS (chi-square)
    sd = point_precision(prob, res)
    free = ~prob.fixed_points
    z = (res.points - scene.points)[free] / sd[free]
    assert 0.6 < np.sqrt(np.mean(z ** 2)) < 1.5
    assert np.all(sd[prob.fixed_points] == 0)


def test_noise_free_problem_is_solved_exactly(make_scene):
    clean = make_scene(noise_px=0.0)
    prob = control_problem(clean, np.random.default_rng(5))
    res = solve(prob, BAOptions(function_tolerance=1e-12))
    assert np.abs(res.points - clean.points).max() < 1e-5
    assert np.sqrt(np.mean(res.residuals ** 2)) < 1e-5


def test_refines_intrinsics(make_scene):
    scene = make_scene(n_points=200, n_cams=10, spread=400.0)  # fills the frame: k1 is observable
    prob = control_problem(scene, np.random.default_rng(7), n_control=20,
                           refine=("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"))
    truth = scene.intrinsics.copy()
    prob.intrinsics = truth + np.array([30.0, 30.0, -8.0, 6.0, 0.02, -0.01, 0.0003, -0.0002, 0.0])
    res = solve(prob)
    assert abs(res.intrinsics[0] - truth[0]) < 3.0 and abs(res.intrinsics[2] - truth[2]) < 3.0
    assert abs(res.intrinsics[4] - truth[4]) < 0.005
    assert np.sqrt(np.mean(res.residuals ** 2)) < 0.25
    held = BAProblem(**{**prob.__dict__, "refine": ()})
    assert solve(held).final_cost > 5 * res.final_cost


@pytest.mark.parametrize("loss", ["huber", "cauchy"])
def test_robust_loss_resists_gross_outliers(scene, loss):
    rng = np.random.default_rng(11)
    bad = rng.choice(len(scene.uv), len(scene.uv) // 20, replace=False)
    uv = scene.uv.copy()
    uv[bad] += rng.uniform(20, 60, (len(bad), 2)) * rng.choice([-1, 1], (len(bad), 2))
    scene.uv = uv
    plain = solve(control_problem(scene, np.random.default_rng(1)))
    robust = solve(control_problem(scene, np.random.default_rng(1)), BAOptions(loss=loss, loss_scale=1.0))
    err_plain = np.linalg.norm(plain.points - scene.points, axis=1).mean()
    err_robust = np.linalg.norm(robust.points - scene.points, axis=1).mean()
    assert err_robust < 0.3 * err_plain
    assert err_robust < 0.15


def test_prior_on_control_points_ties_them_near_truth(scene):
    prob = control_problem(scene, np.random.default_rng(3))
    fixed = prob.fixed_points
    prob.fixed_points = None
    prob.prior_points = scene.points.copy()
    prob.prior_sigma = np.where(fixed, 0.01, np.inf)
    res = solve(prob)
    assert np.abs(res.points[fixed] - scene.points[fixed]).max() < 0.05
    assert np.linalg.norm(res.points - scene.points, axis=1).mean() < 0.1


def test_no_observations_is_a_geometry_error(scene):
    prob = BAProblem(BrownModel(), scene.cams, scene.points, np.zeros(0, int), np.zeros(0, int),
                     np.zeros((0, 2)), intrinsics=scene.intrinsics)
    with pytest.raises(GeometryError):
        solve(prob)


def test_precision_of_an_undetermined_point_is_infinite(scene):
    prob = control_problem(scene, np.random.default_rng(9))
    lone = len(prob.points) - 1
    keep = (prob.obs_pt != lone) | (prob.obs_cam == 0)  # the last point keeps a single ray
    prob.obs_cam, prob.obs_pt, prob.uv = prob.obs_cam[keep], prob.obs_pt[keep], prob.uv[keep]
    res = solve(prob)
    sd = point_precision(prob, res)
    assert np.all(np.isinf(sd[lone]))
    assert np.all(np.isfinite(sd[:lone])) and np.all(sd[~prob.fixed_points][:-1] > 0)
