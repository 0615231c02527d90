"""Calibration: recovers the simulator's lens, equals plain OpenCV on the same detections, rejects bad views."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from cellctl.errors import CaptureError
from cellctl.photogrammetry.boards import BoardSpec, load_board
from cellctl.photogrammetry.calibrate import BoardView, calibrate_views, detect_board_views
from simulators.camera.poses import default_camera
from simulators.camera.raster import RayMap
from simulators.camera.render import Optics
from simulators.camera.simulator import simulate_calibration


def _frames(folder: Path) -> list[tuple[str, np.ndarray]]:
    return [(p.name, cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)) for p in sorted(folder.glob("calib_*.png"))]


@pytest.fixture(scope="module")
def charuco_views(saddle_session) -> tuple[list[BoardView], tuple[int, int]]:
    folder = saddle_session / "calibration"
    views, failed = detect_board_views(_frames(folder), load_board(folder / "board.json"))
    assert not failed and len(views) == 8
    return views, (1536, 1024)


def test_charuco_calibration_recovers_the_simulated_intrinsics(charuco_views, saddle_session, truth_of) -> None:
    views, size = charuco_views
    truth = truth_of(saddle_session)
    K, dist = np.array(truth["K"]), np.array(truth["dist"])
    cal = calibrate_views(views, size)
    cam = cal.camera
    print(f"charuco: rms {cam.rms_px:.3f} px; fx {cam.fx - K[0, 0]:+.2f} fy {cam.fy - K[1, 1]:+.2f} "
          f"cx {cam.cx - K[0, 2]:+.2f} cy {cam.cy - K[1, 2]:+.2f} px; dist error {np.round(cam.dist - dist, 4)}")
    assert cam.rms_px < 0.15 and not cal.rejected
    assert abs(cam.fx / K[0, 0] - 1) < 1e-3 and abs(cam.fy / K[1, 1] - 1) < 1e-3
    assert abs(cam.cx - K[0, 2]) < 1.0 and abs(cam.cy - K[1, 2]) < 1.0
    assert abs(cam.dist[0] - dist[0]) < 0.01 and abs(cam.dist[1] - dist[1]) < 0.05 and abs(cam.dist[4] - dist[4]) < 0.1
    assert np.allclose(cam.dist[2:4], dist[2:4], atol=5e-4)
    # distortion close where the boards were seen: over the central 80 % of the frame the two
    # distortion functions displace a ray by the same amount within 0.2 px (8 views leave the
    # extreme corners, and so k3, less well determined)
    gx, gy = np.meshgrid(np.linspace(0.1, 0.9, 9) * 1535, np.linspace(0.1, 0.9, 7) * 1023)
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1).reshape(-1, 1, 2)
    rays = cv2.undistortPoints(grid, K, dist).reshape(-1, 2)
    pts = np.c_[rays, np.ones(len(rays))]
    eye = np.eye(3)
    d_true = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), eye, dist)[0].reshape(-1, 2) - rays
    d_cal = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), eye, cam.dist)[0].reshape(-1, 2) - rays
    diff = np.abs(d_true - d_cal).max() * K[0, 0]
    print(f"distortion difference over the central 80 %: max {diff:.3f} px")
    assert diff < 0.2
    assert set(cam.per_view_errors) == {v.name for v in views}


def test_equals_plain_opencv_on_circle_grid_frames(tmp_path) -> None:
    """No real circle-grid photos ship offline: synthetic asymmetric-circle frames instead."""
    cam = default_camera((1024, 683))
    simulate_calibration(tmp_path, cam, RayMap.build(cam), 7, "acircles", np.random.default_rng(3), Optics())
    spec = load_board(tmp_path / "board.json")
    views, failed = detect_board_views(_frames(tmp_path), spec)
    assert len(views) >= 6, failed
    ours = calibrate_views(views, cam.image_size)
    obj = [v.obj.astype(np.float32).reshape(-1, 1, 3) for v in views]
    img = [v.img.astype(np.float32).reshape(-1, 1, 2) for v in views]
    rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, cam.image_size, None, None,
                                             criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12))
    assert not ours.rejected
    assert abs(ours.camera.rms_px - rms) < 1e-6
    assert np.allclose(ours.camera.K, K, atol=1e-6) and np.allclose(ours.camera.dist, dist.ravel()[:5], atol=1e-8)
    assert abs(ours.camera.fx / cam.fx - 1) < 5e-3


@pytest.mark.parametrize("pattern", ["chessboard", "circles"])
def test_other_patterns_detect_and_calibrate(tmp_path, pattern: str) -> None:
    cam = default_camera((1024, 683))
    simulate_calibration(tmp_path, cam, RayMap.build(cam), 6, pattern, np.random.default_rng(4), Optics())
    views, failed = detect_board_views(_frames(tmp_path), load_board(tmp_path / "board.json"))
    assert len(views) == 6, failed
    result = calibrate_views(views, cam.image_size)
    assert result.camera.rms_px < 0.2
    assert abs(result.camera.fx / cam.fx - 1) < 1e-2


def test_a_bad_view_is_rejected_and_named(charuco_views) -> None:
    views, size = charuco_views
    rng = np.random.default_rng(0)
    bad = [BoardView(v.name, v.obj, v.img + (rng.normal(0, 3.0, v.img.shape) if i == 2 else 0))
           for i, v in enumerate(views)]
    result = calibrate_views(bad, size)
    assert list(result.rejected) == [views[2].name]
    assert "reprojection error" in result.rejected[views[2].name]
    assert views[2].name not in result.camera.per_view_errors and result.camera.rms_px < 0.3
    plain = calibrate_views(bad, size, reject=False)
    assert plain.camera.rms_px > 3 * result.camera.rms_px


def test_too_few_views_names_them(charuco_views) -> None:
    views, size = charuco_views
    with pytest.raises(CaptureError, match=r"too few usable calibration views: 2 .*calib_000.png, calib_001.png"):
        calibrate_views(views[:2], size)


def test_frames_of_something_else_find_no_board() -> None:
    spec = BoardSpec("charuco", 9, 12, 40.0, 30.0, "DICT_5X5_100")
    noise = np.random.default_rng(0).integers(0, 255, (400, 600), dtype=np.uint8)
    views, failed = detect_board_views([("cat.png", noise), ("blank.png", np.full((400, 600), 128, np.uint8))], spec)
    assert views == [] and set(failed) == {"cat.png", "blank.png"}
    assert "no charuco board" in failed["cat.png"]


def test_board_spec_rejects_nonsense() -> None:
    with pytest.raises(CaptureError, match="pattern"):
        BoardSpec("hexagons", 3, 3, 10.0)
    with pytest.raises(CaptureError, match="not usable"):
        BoardSpec("chessboard", 1, 3, 10.0)
