"""Circle-grid calibration on real photographs (tests/data/calib): every view OpenCV finds, and a
calibration better than OpenCV's flags=0 one, measured in the original pixels and on held-out views."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from cellctl.cli import main as cli_main
from cellctl.photogrammetry.boards import BoardSpec
from cellctl.photogrammetry.calib_refine import held_out_error, opencv_calibration
from cellctl.photogrammetry.calibrate import RELEASE_MIN_VIEWS

DATA = Path(__file__).resolve().parents[1] / "data" / "calib"
SETS = {  # folder: (pattern, rows, cols, spacing mm, OpenCV flags per SOURCE.txt)
    "abhijit_acircles4x11": ("acircles", 11, 4, 5.0, cv2.CALIB_CB_ASYMMETRIC_GRID),
    "rosi_kinect_circles10x10": ("circles", 10, 10, 25.4, cv2.CALIB_CB_SYMMETRIC_GRID),
}


def _images(name: str) -> list[tuple[str, np.ndarray]]:
    files = sorted((DATA / name).glob("*.png"))
    return [(p.name, cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)) for p in files]


@pytest.mark.parametrize("name", list(SETS))
def test_every_view_opencv_finds_is_found_with_the_same_centres(name: str) -> None:
    pattern, rows, cols, spacing, flags = SETS[name]
    spec = BoardSpec(pattern, rows, cols, spacing)
    for fname, g in _images(name):
        ok, c = cv2.findCirclesGrid(g, (cols, rows), flags=flags)
        got = spec.detect(g)
        assert ok and got is not None, fname
        ours, theirs = got[1], c.reshape(-1, 2)
        d = np.linalg.norm(ours[:, None, :] - theirs[None, :, :], axis=2).min(axis=1)
        assert d.max() < 0.05, (fname, d.max())


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SETS))
def test_calibrate_beats_opencv_on_real_photos(name: str, tmp_path, capsys) -> None:
    """``cellctl calibrate``: refined RMS (own refined points, original pixels) below OpenCV's on the same views:
    <= 0.8x with the board released (10 asymmetric-grid views); with 6 Kinect views (fewer than
    RELEASE_MIN_VIEWS) only the centres are refined, and the focal length stays within 1 % of OpenCV's."""
    pattern, rows, cols, spacing, flags = SETS[name]
    out = tmp_path / "camera.json"
    rc = cli_main(["calibrate", str(DATA / name), "-o", str(out), "--pattern", pattern, "--rows", str(rows),
                   "--cols", str(cols), "--size", str(spacing)])
    assert rc == 0
    doc = json.loads(out.read_text())
    n = len(_images(name))
    assert len(doc["views_used"]) == n and not doc["views_rejected"] and not doc["views_without_board"]
    ref = doc["refinement"]
    spec = BoardSpec(pattern, rows, cols, spacing)
    pts = [cv2.findCirclesGrid(g, (cols, rows), flags=flags)[1].reshape(-1, 2) for _, g in _images(name)]
    cv_rms, K, _, _, _ = opencv_calibration(spec.object_points(), pts, (640, 480))
    print(f"{name}: ours {doc['rms_px']:.4f} px, OpenCV {cv_rms:.4f} px ({doc['rms_px'] / cv_rms:.3f}x), "
          f"{ref['rounds']} rounds, board released {ref['board_released']}")
    assert abs(ref["opencv_rms_px"] - cv_rms) < 1e-3          # the same views, the same OpenCV calibration
    assert ref["centres_refined"] == ref["centres"]
    assert ref["board_released"] == (n >= RELEASE_MIN_VIEWS)
    if ref["board_released"]:
        assert doc["rms_px"] <= 0.8 * cv_rms
    else:
        assert doc["rms_px"] < 0.97 * cv_rms
        assert abs(doc["K"][0][0] / K[0, 0] - 1) < 0.01 and abs(doc["K"][1][1] / K[1, 1] - 1) < 0.01


@pytest.mark.slow
def test_held_out_error_lower_than_opencv() -> None:
    """Leave one view out (asymmetric set, 10 views; 2 of them held out in turn, to keep the test short; the
    benchmark holds out every view of both sets): fit only the left-out view's pose; ours predicts it better."""
    pattern, rows, cols, spacing, flags = SETS["abhijit_acircles4x11"]
    spec = BoardSpec(pattern, rows, cols, spacing)
    imgs = _images("abhijit_acircles4x11")
    grays = [g for _, g in imgs]
    pts = [cv2.findCirclesGrid(g, (cols, rows), flags=flags)[1].reshape(-1, 2).astype(float) for g in grays]
    obj = spec.object_points()
    fixed = (0, cols - 1, len(obj) - 1)
    views = [0, 5]
    theirs = held_out_error(None, obj, pts, (640, 480), fixed, "opencv", views=views)
    ours = held_out_error(grays, obj, pts, (640, 480), fixed, "refined", views=views)
    rms = lambda v: float(np.sqrt(np.mean(np.square(v))))  # noqa: E731
    print(f"held-out RMS: ours {rms(ours):.4f} px, OpenCV {rms(theirs):.4f} px", file=sys.stderr)
    assert rms(ours) < rms(theirs)
