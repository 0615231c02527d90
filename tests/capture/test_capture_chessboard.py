"""Chessboards: both OpenCV detectors, the better per view, so no usable view is dropped.

No real webcam chessboard photographs are available offline, so the views are synthetic: the
simulator's chessboard rendered blurred (2.5 px), at 15 % contrast and with extra read noise, the
conditions in which ``findChessboardCornersSB`` misses views that the classic detector finds.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from cellctl.photogrammetry.boards import find_chessboard, grid_fit_rms, load_board
from cellctl.photogrammetry.calibrate import calibrate_views, detect_board_views
from simulators.camera.poses import default_camera
from simulators.camera.raster import RayMap
from simulators.camera.render import Optics
from simulators.camera.simulator import simulate_calibration

SIZE = (640, 427)


@pytest.fixture(scope="module")
def poor_boards(tmp_path_factory):
    """Frames, truth, camera, board; the SB detector's corners per frame (None where it fails); the views kept."""
    out = tmp_path_factory.mktemp("chess")
    cam = default_camera(SIZE)
    truth = simulate_calibration(out, cam, RayMap.build(cam), 8, "chessboard", np.random.default_rng(5),
                                 Optics(blur_sigma=2.5, read_noise=3.0))
    spec = load_board(out / "board.json")
    frames, sb = [], []
    for name in truth["frames"]:
        g = cv2.imread(str(out / name), cv2.IMREAD_GRAYSCALE).astype(float)
        g = np.clip(128 + (g - 128) * 0.15, 0, 255).astype(np.uint8)
        frames.append((name, g))
        ok, c = cv2.findChessboardCornersSB(g, (spec.cols, spec.rows), flags=cv2.CALIB_CB_ACCURACY)
        if not ok:
            ok, c = cv2.findChessboardCornersSB(g, (spec.cols, spec.rows),
                                                flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
        sb.append(c.reshape(-1, 2).astype(float) if ok else None)
    views, failed = detect_board_views(frames, spec)
    return truth, cam, spec, sb, views, failed


def _corner_errors(found: np.ndarray, cam, spec, pose) -> np.ndarray:
    """Distance px from each found corner to the nearest true corner (either labelling of the board)."""
    t = cam.project(spec.object_points(), np.array(pose["rvec"]), np.array(pose["t"]))
    return np.linalg.norm(found[:, None, :] - t[None, :, :], axis=2).min(axis=1)


def test_classic_detector_recovers_views_sb_misses(poor_boards) -> None:
    truth, cam, spec, sb, views, failed = poor_boards
    n_sb = sum(c is not None for c in sb)
    print(f"findChessboardCornersSB alone: {n_sb}/8 views; both detectors: {len(views)}/8")
    assert n_sb < 8, "the scene no longer defeats the SB detector; the test shows nothing"
    assert len(views) == 8 and not failed
    errs = np.concatenate([_corner_errors(v.img, cam, spec, p) for v, p in zip(views, truth["poses"])])
    print(f"corner error vs truth: mean {errs.mean():.3f} px, max {errs.max():.3f} px")
    assert errs.mean() < 0.15 and errs.max() < 0.6
    cal = calibrate_views(views, SIZE)
    assert abs(cal.camera.fx / cam.fx - 1) < 0.02 and not cal.rejected


def test_the_better_detection_is_kept_per_view(poor_boards) -> None:
    """Where SB succeeds too, the kept corners are closer to the truth than SB's, or within 0.02 px RMS."""
    truth, cam, spec, sb, views, _ = poor_boards
    compared = 0
    for v, c, pose in zip(views, sb, truth["poses"]):
        if c is None:
            continue
        e_kept = float(np.sqrt(np.mean(_corner_errors(v.img, cam, spec, pose) ** 2)))
        e_sb = float(np.sqrt(np.mean(_corner_errors(c, cam, spec, pose) ** 2)))
        assert e_kept <= e_sb + 0.02, (v.name, e_kept, e_sb)
        compared += 1
    assert compared >= 4


def test_find_chessboard_names_the_detector() -> None:
    board = np.full((300, 400), 230, np.uint8)
    for i in range(5):
        for j in range(7):
            if (i + j) % 2 == 0:
                board[40 + 40 * i: 80 + 40 * i, 40 + 40 * j: 80 + 40 * j] = 25
    board = cv2.GaussianBlur(board, (0, 0), 1.0)
    obj = np.array([(j * 10.0, i * 10.0, 0.0) for i in range(4) for j in range(6)])
    got, which = find_chessboard(board, (6, 4), obj)
    assert got is not None and which in ("sb", "classic") and len(got) == 24
    xs = np.sort(np.unique(np.round(got[:, 0])))
    assert np.allclose(xs, 79.5 + 40 * np.arange(6), atol=0.6)
    assert find_chessboard(np.full((300, 400), 128, np.uint8), (6, 4), obj) == (None, "")


def test_grid_fit_rms_sees_a_displaced_corner() -> None:
    spec_obj = np.array([(j * 30.0, i * 30.0, 0.0) for i in range(6) for j in range(8)])
    cam = default_camera(SIZE)
    img = cam.project(spec_obj, np.array([0.3, -0.2, 0.1]), np.array([-100.0, -80.0, 600.0]))
    assert grid_fit_rms(img, spec_obj) < 0.01
    bad = img.copy()
    bad[20] += (1.0, -0.5)
    assert grid_fit_rms(bad, spec_obj) > 0.1
