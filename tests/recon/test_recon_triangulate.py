"""Linear triangulation, its refinement, and ray angles, against known points."""

from __future__ import annotations

import cv2
import numpy as np

from cellctl.photogrammetry.camera_model import CameraModel
from cellctl.photogrammetry.rotation import rotation_matrices
from cellctl.photogrammetry.triangulate import ray_angles, refine_points, triangulate_linear


def test_linear_then_refined(scene):
    cam = CameraModel(scene.K, scene.dist, scene.size)
    rm = rotation_matrices(scene.rvecs)
    xn = cam.undistort(scene.uv)
    n = len(scene.points)
    lin = triangulate_linear(rm, scene.tvecs, xn, scene.obs_cam, scene.obs_pt, n)
    err_lin = np.linalg.norm(lin - scene.points, axis=1)
    assert err_lin.max() < 0.5  # mm, 0.2 px noise at ~1 m
    ref, res = refine_points(lin, scene.rvecs, scene.tvecs, scene.intrinsics, scene.uv, scene.obs_cam, scene.obs_pt)
    lin_res = np.vstack([cv2.projectPoints(lin[scene.obs_pt[scene.obs_cam == c]], scene.rvecs[c], scene.tvecs[c],
                                           scene.K, scene.dist)[0].reshape(-1, 2) - scene.uv[scene.obs_cam == c]
                         for c in range(len(scene.rvecs))])
    assert np.sum(res ** 2) < np.sum(lin_res ** 2)          # refinement lowers the reprojection error
    assert np.linalg.norm(ref - scene.points, axis=1).mean() <= err_lin.mean() * 1.05


def test_noise_free_is_exact_and_single_rays_are_nan(make_scene):
    scene = make_scene(noise_px=0.0)
    cam = CameraModel(scene.K, scene.dist, scene.size)
    rm = rotation_matrices(scene.rvecs)
    keep = (scene.obs_pt != 0) | (scene.obs_cam == 0)        # point 0 keeps one ray
    pts = triangulate_linear(rm, scene.tvecs, cam.undistort(scene.uv[keep]), scene.obs_cam[keep],
                             scene.obs_pt[keep], len(scene.points))
    assert np.all(np.isnan(pts[0]))
    assert np.abs(pts[1:] - scene.points[1:]).max() < 1e-5
    centres = np.array([-r.T @ t for r, t in zip(rm, scene.tvecs)])
    ang = ray_angles(centres, scene.points, scene.obs_cam, scene.obs_pt)
    assert np.all(ang > np.radians(60))                       # a ring of cameras: wide convergence
