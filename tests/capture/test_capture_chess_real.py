"""Chessboard calibration on real webcam photos (tests/data/calib/opencv_stereo_chess9x6: OpenCV's own
left/right sample images, 640x480, 9x6 inner corners).  ``findChessboardCornersSB`` alone misses
views there that the classic ``findChessboardCorners`` finds; ours runs both and keeps every view.

Expected values from outside our code: OpenCV's own calibration of the left camera shipped with the
images (left_intrinsics.yml: all 13 views, 0.3926 px, fx 535.92) and OpenCV's detectors run here."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from cellctl.cli import main as cli_main
from cellctl.photogrammetry.boards import BoardSpec, find_chessboard

DATA = Path(__file__).resolve().parents[1] / "data" / "calib" / "opencv_stereo_chess9x6"
SIZE = (9, 6)                                  # inner corners (cols, rows)
SPEC = BoardSpec("chessboard", 6, 9, 25.0)


def _reference() -> cv2.FileStorage:
    return cv2.FileStorage(str(DATA / "left_intrinsics.yml"), cv2.FILE_STORAGE_READ)


def _photos(side: str) -> list[tuple[str, np.ndarray]]:
    return [(p.name, cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)) for p in sorted(DATA.glob(f"{side}*.jpg"))]


def test_sb_alone_drops_real_views_and_ours_keeps_every_one() -> None:
    missed_by_sb = []
    for name, g in _photos("left") + _photos("right"):
        sb_ok, _ = cv2.findChessboardCornersSB(g, SIZE)
        classic_ok, classic = cv2.findChessboardCorners(g, SIZE)
        assert classic_ok, name                            # the classic detector finds every photo
        if not sb_ok:
            missed_by_sb.append(name)
        ours, which = find_chessboard(g, SIZE, SPEC.object_points())
        assert ours is not None and which in ("sb", "classic"), name
        # the same corners in the same order as OpenCV's classic detection refined with cornerSubPix (the
        # detectors differ by up to ~2 px on these blurred photos; a corner off by one is a square, 25-40 px),
        # in either order: the two detectors may number a 9x6 board from opposite corners
        crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.1)
        classic = cv2.cornerSubPix(g, classic, (5, 5), (-1, -1), crit).reshape(-1, 2)
        d = min(np.linalg.norm(ours - c, axis=1).max() for c in (classic, classic[::-1]))
        assert d < 3.0, (name, d)
    assert len(missed_by_sb) >= 2, missed_by_sb            # the reason for running both detectors


def test_per_view_choice_beats_either_detector_alone() -> None:
    """Calibrating on our per-view choice gives a lower RMS than SB alone (its accurate mode, which finds
    all 13 left views) and than the classic detector refined as OpenCV's calibration sample does
    (cornerSubPix 11x11; that reproduces the RMS of OpenCV's own calibration file)."""
    obj = SPEC.object_points().astype(np.float32)
    photos = _photos("left")
    ours = [find_chessboard(g, SIZE, SPEC.object_points())[0] for _, g in photos]
    sb = [c for ok, c in (cv2.findChessboardCornersSB(g, SIZE, flags=cv2.CALIB_CB_ACCURACY) for _, g in photos) if ok]
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.1)
    classic = [cv2.cornerSubPix(g, cv2.findChessboardCorners(g, SIZE)[1], (11, 11), (-1, -1), crit) for _, g in photos]

    def rms(points: list[np.ndarray]) -> float:
        return cv2.calibrateCamera([obj] * len(points), [np.float32(p).reshape(-1, 1, 2) for p in points],
                                   (640, 480), None, None)[0]

    r_ours, r_sb, r_classic = rms(ours), rms(sb), rms(classic)
    assert len(ours) == len(sb) == 13
    assert r_ours < r_sb and r_ours < 0.8 * r_classic, (r_ours, r_sb, r_classic)
    assert r_classic == pytest.approx(_reference().getNode("avg_reprojection_error").real(), abs=0.02)


@pytest.mark.parametrize("side", ["left", "right"])
def test_cellctl_calibrate_uses_all_real_views(side: str, tmp_path: Path) -> None:
    frames = tmp_path / side
    frames.mkdir()
    for p in sorted(DATA.glob(f"{side}*.jpg")):
        (frames / p.name).write_bytes(p.read_bytes())
    out = tmp_path / "camera.json"
    rc = cli_main(["calibrate", str(frames), "-o", str(out), "--pattern", "chessboard", "--rows", "6",
                   "--cols", "9", "--size", "25"])
    assert rc == 0
    doc = json.loads(out.read_text())
    assert len(doc["views_used"]) == 13 and not doc["views_rejected"] and not doc["views_without_board"]
    ref = _reference()
    assert doc["rms_px"] < ref.getNode("avg_reprojection_error").real()
    if side == "left":                                   # OpenCV's own calibration of this camera
        k = ref.getNode("camera_matrix").mat()
        assert doc["K"][0][0] == pytest.approx(k[0, 0], rel=0.01)
        assert doc["K"][0][2] == pytest.approx(k[0, 2], abs=5.0) and doc["K"][1][2] == pytest.approx(k[1, 2], abs=5.0)
