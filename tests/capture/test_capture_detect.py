"""Target detection against the simulator's truth: marker ids and corners, dot centroids, blob rejection."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

from cellctl.errors import CaptureError
from cellctl.photogrammetry.detect import detect_dots, detect_markers, find_blobs, markers_mask, require_markers
from cellctl.photogrammetry.plate import load_plate
from simulators.camera.simulator import SimSettings, simulate


def _dot_errors(folder, truth) -> tuple[np.ndarray, int, int]:
    """Distances px from each fully visible true dot to its detection; misses; detections with no dot."""
    plate = load_plate(folder / "plate.json")
    errs, missed, extra = [], 0, 0
    for v in truth["views"]:
        gray = cv2.imread(str(folder / v["frame"]), cv2.IMREAD_GRAYSCALE)
        dots = detect_dots(gray, markers_mask(gray.shape, detect_markers(gray, plate)))
        uv = np.array(v["dots"]["uv"])
        # accuracy on dots seen whole and within 75 deg of face-on (the detector's elongation limit
        # admits up to ~78 deg)
        full = np.array(v["dots"]["full"]) & (np.array(v["dots"]["incidence_deg"]) <= 75.0)
        d, _ = cKDTree(dots).query(uv[full], distance_upper_bound=2.0)
        errs += list(d[np.isfinite(d)])
        missed += int((~np.isfinite(d)).sum())
        d2, _ = cKDTree(uv).query(dots)
        extra += int((d2 > 3).sum())
    return np.asarray(errs), missed, extra


def test_markers_identified_with_correct_ids_and_corners(saddle_session, truth_of) -> None:
    truth = truth_of(saddle_session)
    plate = load_plate(saddle_session / "plate.json")
    K, dist = np.array(truth["K"]), np.array(truth["dist"])
    errs = []
    for v in truth["views"]:
        gray = cv2.imread(str(saddle_session / v["frame"]), cv2.IMREAD_GRAYSCALE)
        found = detect_markers(gray, plate)
        visible = {int(k) for k in v["markers"]}
        assert len(visible & set(found)) >= 0.9 * len(visible)
        for mid, corners in found.items():
            # every id found is a real plate marker at the place the truth projects it to
            uv, _ = cv2.projectPoints(plate.markers[mid], np.array(v["rvec"]), np.array(v["t"]), K, dist)
            e = np.linalg.norm(corners - uv.reshape(4, 2), axis=1)
            assert e.max() < 0.5, (v["frame"], mid, e)
            errs += list(e)
    errs = np.asarray(errs)
    print(f"marker corners: mean {errs.mean():.3f} median {np.median(errs):.3f} max {errs.max():.3f} px (1536x1024)")
    assert errs.mean() < 0.08


def test_dot_centroids_within_0_05_px(saddle_session, truth_of) -> None:
    errs, missed, extra = _dot_errors(saddle_session, truth_of(saddle_session))
    print(f"dots (1536x1024): n {len(errs)} mean {errs.mean():.4f} median {np.median(errs):.4f} "
          f"max {errs.max():.4f} px; missed {missed}, unmatched detections {extra}")
    assert len(errs) >= 120 and missed <= 0.03 * len(errs) and extra <= 3 * 3
    assert errs.mean() <= 0.05 and np.median(errs) <= 0.05 and errs.max() < 0.4


def test_default_resolution_dots_and_markers(tmp_path, truth_of) -> None:
    """One 3072x2048 view of the sphere cap: the accuracy target at full resolution."""
    simulate(tmp_path, SimSettings(scene="sphere", views=1, seed=7, calib_views=0))
    truth = truth_of(tmp_path)
    errs, missed, extra = _dot_errors(tmp_path, truth)
    print(f"dots (3072x2048): n {len(errs)} mean {errs.mean():.4f} median {np.median(errs):.4f} max {errs.max():.4f} px")
    assert len(errs) >= 35 and missed == 0 and extra <= 3 and errs.mean() <= 0.05 and errs.max() < 0.2


def test_non_dot_blobs_are_rejected_by_shape_size_and_contrast(spurious_session, truth_of) -> None:
    truth = truth_of(spurious_session)
    plate = load_plate(spurious_session / "plate.json")
    rejected = {"streak": 0, "ring": 0, "large": 0, "faint": 0}
    total = dict.fromkeys(rejected, 0)
    specks_found = specks = 0
    for v in truth["views"]:
        gray = cv2.imread(str(spurious_session / v["frame"]), cv2.IMREAD_GRAYSCALE)
        dots = detect_dots(gray, markers_mask(gray.shape, detect_markers(gray, plate)))
        tree = cKDTree(dots)
        for b in v["spurious"]:
            hit = tree.query(b["uv"])[0] < 4.0
            if b["kind"] == "speck":
                specks += 1
                specks_found += hit
            else:
                total[b["kind"]] += 1
                rejected[b["kind"]] += not hit
        # the real dots are still found
        uv = np.array(v["dots"]["uv"])[np.array(v["dots"]["full"])]
        assert (tree.query(uv)[0] < 1.0).mean() > 0.97
    for kind in rejected:
        assert total[kind] > 0 and rejected[kind] >= 0.9 * total[kind], (kind, rejected, total)
    # dot-like specks cannot be told apart in one image: they pass, for the multi-view matcher to reject
    assert specks_found >= 0.5 * specks


def test_blob_verdicts_on_drawn_shapes() -> None:
    img = np.full((200, 400), 120, np.uint8)
    cv2.circle(img, (50, 50), 6, 200, -1, cv2.LINE_AA)          # a dot
    cv2.ellipse(img, (150, 50), (30, 3), 20, 0, 360, 200, -1)   # a streak
    cv2.circle(img, (250, 50), 9, 200, 3)                        # a ring
    cv2.circle(img, (350, 50), 6, 128, -1)                       # too faint
    img[128:164, 28:64] = 10                                     # a white bit in black ink (one bit wide)
    img[140:152, 40:52] = 230
    blobs = {(round(b.x / 50), round(b.y / 50)): b for b in find_blobs(img)}
    assert blobs[(1, 1)].accepted
    assert not blobs[(3, 1)].accepted and blobs[(3, 1)].reason == "elongated"
    assert not blobs[(5, 1)].accepted
    assert (7, 1) not in blobs or not blobs[(7, 1)].accepted
    assert not blobs[(1, 3)].accepted and "surround" in blobs[(1, 3)].reason
    assert len(detect_dots(img)) == 1


def test_mask_excludes_regions_and_must_match_the_image() -> None:
    img = np.full((100, 100), 100, np.uint8)
    cv2.circle(img, (50, 50), 5, 190, -1, cv2.LINE_AA)
    assert len(detect_dots(img)) == 1
    mask = np.full(img.shape, 255, np.uint8)
    mask[40:60, 40:60] = 0
    assert len(detect_dots(img, mask)) == 0
    with pytest.raises(CaptureError, match="mask"):
        detect_dots(img, np.ones((10, 10), np.uint8))


def test_no_coded_targets_visible_is_a_capture_error() -> None:
    blank = np.full((480, 640), 128, np.uint8)
    from cellctl.photogrammetry.plate import default_plate

    found = detect_markers(blank, default_plate())
    assert found == {}
    with pytest.raises(CaptureError, match=r"view_007.png: no coded targets"):
        require_markers("view_007.png", found)


def _inside(poly: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Points strictly inside a convex polygon given counter-clockwise or clockwise."""
    signs = []
    for k in range(len(poly)):
        (x0, y0), (x1, y1) = poly[k], poly[(k + 1) % len(poly)]
        signs.append((x1 - x0) * (y - y0) - (y1 - y0) * (x - x0) > 0)
    return np.logical_and.reduce(signs) | np.logical_and.reduce([~q for q in signs])


def _square_image(corners: np.ndarray, size: tuple[int, int], ss: int = 8) -> np.ndarray:
    """A black quadrilateral on white paper on grey: exact coverage sampled at ss x ss points per pixel."""
    w, h = size
    ys, xs = np.mgrid[0:h * ss, 0:w * ss]
    x = (xs + 0.5) / ss - 0.5
    y = (ys + 0.5) / ss - 0.5
    c = corners.mean(axis=0)
    big = np.full(x.shape, 120.0)
    big[_inside((corners - c) * 1.5 + c, x, y)] = 235.0
    big[_inside(corners, x, y)] = 20.0
    img = big.reshape(h, ss, w, ss).mean(axis=(1, 3)).astype(np.float32)
    return cv2.GaussianBlur(img, (0, 0), 0.7)


def test_edge_refinement_of_l_corners() -> None:
    from cellctl.photogrammetry.marker_edges import refine_quad

    true = np.array([[61.3, 40.7], [139.2, 52.1], [128.6, 131.9], [50.4, 118.3]])
    img = _square_image(true, (200, 180)).astype(np.float32)
    start = true + np.random.default_rng(0).uniform(-0.8, 0.8, true.shape)
    got = refine_quad(img, refine_quad(img, start))
    assert got is not None and np.abs(got - true).max() < 0.05
    # cover most of one edge's surroundings with something dark: the corners are refused, not biased
    img[40:140, 120:200] = 90
    assert refine_quad(img, start) is None
