"""Analytic Jacobians of the projection models against central finite differences."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from cellctl.photogrammetry.projection import BalModel, BrownModel
from cellctl.photogrammetry.rotation import rotate_points, rotate_points_jacobian, rotation_matrices


def numeric(f, x: np.ndarray, eps: float) -> np.ndarray:
    """Central-difference derivative of f (vector -> (N, 2)) over the columns of x."""
    cols = []
    for j in range(x.size):
        d = np.zeros_like(x)
        d.flat[j] = eps
        cols.append((f(x + d) - f(x - d)) / (2 * eps))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("w", [[0.3, -0.2, 0.9], [1e-9, 0.0, 2e-9], [0.0, 0.0, 0.0], [2.5, 1.0, -0.4]])
def test_rotation_matches_opencv_and_its_derivative(w):
    w = np.array([w])
    x = np.array([[10.0, -3.0, 7.0]])
    r = rotation_matrices(w)
    ref, _ = cv2.Rodrigues(w[0])
    assert np.allclose(r[0], ref, atol=1e-12)
    assert np.allclose(rotate_points(w, x), x @ ref.T, atol=1e-10)
    jac = rotate_points_jacobian(w, r, x)[0]
    num = numeric(lambda ww: rotate_points(ww.reshape(1, 3), x)[0], w[0], 1e-6)
    assert np.allclose(jac, num, atol=1e-6)


def test_brown_projection_matches_cv2(scene):
    model = BrownModel()
    uv = model.project(scene.cams, scene.intrinsics, scene.obs_cam, scene.points[scene.obs_pt])
    ref = np.vstack([cv2.projectPoints(scene.points, scene.rvecs[c], scene.tvecs[c], scene.K, scene.dist)[0]
                     .reshape(-1, 2) for c in range(len(scene.rvecs))])
    assert np.abs(uv - ref).max() < 1e-8


@pytest.mark.parametrize("model", [BrownModel(), BalModel()], ids=["brown", "bal"])
def test_jacobians_match_finite_differences(model, scene):
    rng = np.random.default_rng(3)
    n = 12
    idx = rng.choice(len(scene.obs_cam), n, replace=False)
    cam_idx = np.arange(n)
    x = scene.points[scene.obs_pt[idx]]
    if isinstance(model, BalModel):
        # BAL cameras look down -z: flip the camera frame, pick BAL-sized f and distortion
        cams = scene.cams[scene.obs_cam[idx]].copy()
        flip = np.array([[1, 0, 0], [0, -1, 0], [0, 0, -1.0]])
        for i in range(n):
            rm, _ = cv2.Rodrigues(cams[i, :3])
            cams[i, :3] = cv2.Rodrigues(flip @ rm)[0].ravel()
            cams[i, 3:6] = flip @ cams[i, 3:6]
        cams = np.hstack([cams, np.column_stack([np.full(n, 500.0), np.full(n, -0.1), np.full(n, 0.02)])])
        intr = np.zeros(0)
    else:
        cams = scene.cams[scene.obs_cam[idx]]
        intr = scene.intrinsics
    uv, jc, jx, ji = model.jacobians(cams, intr, cam_idx, x)
    assert np.allclose(uv, model.project(cams, intr, cam_idx, x))
    for i in range(n):
        def f_cam(c, i=i):
            cc = cams.copy()
            cc[i] = c
            return model.project(cc, intr, cam_idx[i:i + 1], x[i:i + 1])[0]
        num_c = numeric(f_cam, cams[i].copy(), 1e-6)
        assert np.allclose(jc[i], num_c, rtol=1e-5, atol=1e-4 * np.abs(num_c).max()), f"camera Jacobian, obs {i}"
        num_x = numeric(lambda p, i=i: model.project(cams, intr, cam_idx[i:i + 1], p.reshape(1, 3))[0],
                        x[i].copy(), 1e-4)
        assert np.allclose(jx[i], num_x, rtol=1e-5, atol=1e-6 * np.abs(num_x).max()), f"point Jacobian, obs {i}"
        if intr.size:
            num_i = numeric(lambda k, i=i: model.project(cams, k, cam_idx[i:i + 1], x[i:i + 1])[0],
                            intr.copy(), 1e-7)
            assert np.allclose(ji[i], num_i, rtol=1e-5, atol=1e-5 * np.abs(num_i).max()), f"intrinsics, obs {i}"


@pytest.mark.parametrize("model", [BrownModel(), BalModel()], ids=["brown", "bal"])
def test_observation_order_does_not_matter(model, scene):
    cams = scene.cams if isinstance(model, BrownModel) else np.hstack([scene.cams, np.tile([500.0, -0.1, 0.02], (len(scene.cams), 1))])
    intr = scene.intrinsics if isinstance(model, BrownModel) else np.zeros(0)
    x = scene.points[scene.obs_pt]
    ordered = model.jacobians(cams, intr, scene.obs_cam, x)      # sorted by camera: one GEMM a camera
    perm = np.random.default_rng(0).permutation(len(x))
    shuffled = model.jacobians(cams, intr, scene.obs_cam[perm], x[perm])   # gathered per observation
    for a, b in zip(ordered, shuffled):
        assert np.allclose(a[perm], b, rtol=1e-12, atol=1e-9)
    assert np.allclose(model.project(cams, intr, scene.obs_cam[perm], x[perm]), ordered[0][perm])
