"""Perspective-correct circle centres: re-detection in the rectified board plane against the simulator's
truth, and the dot-centroid offset model against a brute-force ray-cast raster of a tilted disc."""

from __future__ import annotations

import cv2
import numpy as np

from cellctl.photogrammetry.boards import load_board
from cellctl.photogrammetry.calib_refine import refine_calibration
from cellctl.photogrammetry.calibrate import detect_board_views
from cellctl.photogrammetry.dot_bias import centroid_offsets, local_surfaces
from simulators.camera.poses import default_camera
from simulators.camera.raster import RayMap
from simulators.camera.render import Optics
from simulators.camera.simulator import simulate_calibration


def test_rectified_redetection_lands_closer_to_the_true_centres(tmp_path) -> None:
    cam = default_camera((1024, 683))
    truth = simulate_calibration(tmp_path, cam, RayMap.build(cam), 7, "acircles", np.random.default_rng(3), Optics())
    spec = load_board(tmp_path / "board.json")
    frames = [(n, cv2.imread(str(tmp_path / n), cv2.IMREAD_GRAYSCALE)) for n in truth["frames"]]
    views, _ = detect_board_views(frames, spec)
    assert len(views) >= 6
    poses = {n: p for n, p in zip(truth["frames"], truth["poses"])}
    obj = spec.object_points()
    true = [cam.project(obj, np.array(poses[v.name]["rvec"]), np.array(poses[v.name]["t"])) for v in views]
    grays = [dict(frames)[v.name] for v in views]
    cal = refine_calibration(grays, obj, [v.img for v in views], cam.image_size, (0, spec.cols - 1, len(obj) - 1),
                             release=False)
    e_cv = np.concatenate([np.linalg.norm(v.img - t, axis=1) for v, t in zip(views, true)])
    e_ours = np.concatenate([np.linalg.norm(p - t, axis=1) for p, t in zip(cal.points, true)])
    print(f"centre error vs truth: OpenCV mean {e_cv.mean():.4f} max {e_cv.max():.4f} px; "
          f"refined mean {e_ours.mean():.4f} max {e_ours.max():.4f} px; fx {cal.K[0, 0]:.2f} (true {cam.fx:.2f})")
    assert e_ours.mean() < 0.9 * e_cv.mean() and e_ours.mean() < 0.03
    assert abs(cal.K[0, 0] / cam.fx - 1) < 2e-3


def _look(cam_c: np.ndarray, target: np.ndarray) -> np.ndarray:
    z = target - cam_c
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    return np.vstack([x, np.cross(z, x), z])


def test_dot_offset_model_matches_a_ray_cast_raster() -> None:
    """Area centroid of a disc (r 2.5 mm in x, y) lifted onto a tilted plane, seen at ~1 m: model vs ray casting."""
    K = np.array([[2890.0, 0, 1536], [0, 2890.0, 1024], [0, 0, 1]])
    for a, b, cam_c in [(0.6, -0.3, np.array([500.0, 300.0, 800.0])), (0.0, 0.0, np.array([0.0, -600.0, 800.0]))]:
        c = np.array([30.0, -20.0, 40.0])
        R = _look(cam_c, np.array([100.0, 50.0, 0.0]))
        t = -R @ cam_c
        rv = cv2.Rodrigues(R)[0].ravel()
        model = centroid_offsets(c[None], np.array([[a, b, 0, 0, 0]]), 2.5, [rv], [t], K, np.zeros(5),
                                 np.array([0]), np.array([0]))[0]
        uc = cv2.projectPoints(c[None], rv, t, K, np.zeros(5))[0].ravel()
        g = np.arange(-15, 15, 0.02)
        U, V = np.meshgrid(uc[0] + g, uc[1] + g)
        dirs = R.T @ (np.linalg.inv(K) @ np.vstack([U.ravel(), V.ravel(), np.ones(U.size)]))
        n = np.array([a, b, -1.0])
        X = cam_c[:, None] + ((n @ (c - cam_c)) / (n @ dirs)) * dirs
        inside = (X[0] - c[0]) ** 2 + (X[1] - c[1]) ** 2 < 2.5 ** 2
        raster = np.array([U.ravel()[inside].mean() - uc[0], V.ravel()[inside].mean() - uc[1]])
        assert np.linalg.norm(raster) > 0.005                     # the bias is there to be found
        assert np.linalg.norm(model - raster) < 0.1 * np.linalg.norm(raster) + 5e-4, (model, raster)


def test_local_surfaces_recover_a_sphere_and_ignore_the_plate_across_the_rim() -> None:
    R = 260.0
    xs = np.arange(-150.0, 151.0, 50.0)
    pts = []
    for x in xs:
        for y in xs:
            r2 = x * x + y * y
            pts.append((x, y, np.sqrt(R * R - r2) - R + 100.0) if r2 < 140 ** 2 else (x, y, 0.0))
    pts = np.array(pts)
    s = local_surfaces(pts)
    apex = int(np.argmin(np.hypot(pts[:, 0], pts[:, 1])))
    assert abs(s[apex, 2] + 1 / R) < 0.1 / R and abs(s[apex, 4] + 1 / R) < 0.1 / R
    corner = int(np.argmax(np.hypot(pts[:, 0], pts[:, 1])))         # a plate dot next to the cap
    assert np.allclose(s[corner], 0.0, atol=1e-9)
