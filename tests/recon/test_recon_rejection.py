"""Outlier rejection around the bundle adjustment finds gross errors and estimates precisions."""

from __future__ import annotations

import numpy as np

from cellctl.photogrammetry.ba import BAProblem
from cellctl.photogrammetry.projection import BrownModel
from cellctl.photogrammetry.rejection import RejectionSettings, solve_with_rejection


def problem(scene, uv, rng, n_control=10):
    cams = scene.cams + np.hstack([rng.normal(0, 0.005, (len(scene.cams), 3)), rng.normal(0, 3, (len(scene.cams), 3))])
    pts = scene.points + rng.normal(0, 2, scene.points.shape)
    fixed = np.zeros(len(pts), bool)
    fixed[:n_control] = True
    pts[fixed] = scene.points[fixed]
    return BAProblem(BrownModel(), cams, pts, scene.obs_cam, scene.obs_pt, uv, intrinsics=scene.intrinsics,
                     fixed_points=fixed, obs_sigma=np.ones(len(uv)))


def test_gross_outliers_are_found(make_scene):
    scene = make_scene(n_points=80, noise_px=0.1, seed=3)
    rng = np.random.default_rng(4)
    bad = rng.choice(len(scene.uv), len(scene.uv) // 20, replace=False)
    uv = scene.uv.copy()
    uv[bad] += rng.uniform(3, 40, (len(bad), 2)) * rng.choice([-1, 1], (len(bad), 2))
    out = solve_with_rejection(problem(scene, uv, rng))
    rejected = np.flatnonzero(~out.keep)
    assert set(bad) <= set(rejected)                       # every gross error found
    assert len(set(rejected) - set(bad)) < 0.02 * len(uv)  # few good observations lost
    assert abs(out.sigma[0] - 0.1) < 0.03                  # the precision of the good ones, px
    err = np.linalg.norm(out.result.points - scene.points, axis=1)
    assert err.mean() < 0.05                               # mm
    assert len(out.problem.uv) == int(out.keep.sum())


def test_groups_get_their_own_precision(make_scene):
    scene = make_scene(n_points=80, noise_px=0.0, seed=5)
    rng = np.random.default_rng(6)
    groups = (np.arange(len(scene.uv)) % 3 == 0).astype(int)   # a third are worse observations
    uv = scene.uv + rng.normal(0, 1, scene.uv.shape) * np.where(groups == 1, 0.3, 0.05)[:, None]
    out = solve_with_rejection(problem(scene, uv, rng), groups)
    assert abs(out.sigma[0] - 0.05) < 0.015 and abs(out.sigma[1] - 0.3) < 0.08


def test_points_that_lose_most_observations_are_dropped(make_scene):
    scene = make_scene(n_points=60, noise_px=0.05, seed=7)
    rng = np.random.default_rng(8)
    uv = scene.uv.copy()
    victim = 30
    rows = np.flatnonzero(scene.obs_pt == victim)
    uv[rows[: len(rows) * 2 // 3]] += 25.0                     # most of its images are wrong
    out = solve_with_rejection(problem(scene, uv, rng), settings=RejectionSettings(keep_fraction=0.6))
    assert not out.keep[rows].any()
    assert out.unstable_points + out.dropped_points >= 1


def test_a_point_that_loses_only_its_steep_images_is_kept(make_scene):
    """Half of a point's images are steep views (relative precision 1.5, a quarter of its weight each
    against a face-on one: 1 / 1.5^2 = 0.44) and all of them are 1 px off (an edge target beside the
    rim, seen at 75 degrees: 0.3-0.6 px). It loses half its images but less than a third of its weight: it keeps its
    consistent face-on ones, and the point is where they put it. Losing as many face-on images still
    drops a point (above)."""
    scene = make_scene(n_points=60, noise_px=0.05, seed=7)
    rng = np.random.default_rng(8)
    uv = scene.uv.copy()
    victim = 30
    rows = np.flatnonzero(scene.obs_pt == victim)
    steep = rows[: len(rows) // 2]
    ang = rng.uniform(0, 2 * np.pi, len(steep))
    uv[steep] += 1.0 * np.column_stack([np.cos(ang), np.sin(ang)])      # 1 px off, each its own way
    prob = problem(scene, uv, rng)
    sigma = np.ones(len(uv))
    sigma[steep] = 1.5
    prob = BAProblem(prob.model, prob.cams, prob.points, prob.obs_cam, prob.obs_pt, prob.uv,
                     intrinsics=prob.intrinsics, fixed_points=prob.fixed_points, obs_sigma=sigma)
    out = solve_with_rejection(prob, settings=RejectionSettings(keep_fraction=0.6))
    assert not out.keep[steep].any() and out.keep[np.setdiff1d(rows, steep)].all()
    assert out.unstable_points == 0
    assert np.linalg.norm(out.result.points[victim] - scene.points[victim]) < 0.05   # mm
