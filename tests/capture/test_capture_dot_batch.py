"""The batched dot measurement against the one-blob-at-a-time reference, and the rejection of cut dots."""

from __future__ import annotations

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

from cellctl.photogrammetry.detect import DotParams, _reject_odd_sizes, detect_markers, find_blobs, markers_mask
from cellctl.photogrammetry.plate import load_plate
from simulators.camera.simulator import SimSettings, dense_dot_grid, simulate
from tests.capture.dot_reference import reference_blobs

NO_SKEW_TEST = replace(DotParams(), max_skew=np.inf)   # the reference predates the skew test


@pytest.fixture(scope="module")
def dense_frame(tmp_path_factory):
    """One 1536x1024 view of the cylinder under the default dense grid (12 mm pitch) with 20 % spurious blobs."""
    out = tmp_path_factory.mktemp("dense")
    pitch, radius = dense_dot_grid((1536, 1024))
    simulate(out, SimSettings(scene="cylinder", views=1, seed=3, resolution=(1536, 1024), dot_pitch=pitch,
                              dot_radius=radius, calib_views=0, spurious=0.2))
    gray = cv2.imread(str(out / "view_000.png"), cv2.IMREAD_GRAYSCALE)
    truth = json.loads((out / "truth.json").read_text(encoding="utf-8"))["views"][0]
    return gray, markers_mask(gray.shape, detect_markers(gray, load_plate(out / "plate.json"))), truth


def test_batched_measurement_equals_the_per_blob_reference(dense_frame) -> None:
    gray, mask, _ = dense_frame
    ref = _reject_odd_sizes(reference_blobs(gray, mask, NO_SKEW_TEST), NO_SKEW_TEST)
    new = find_blobs(gray, mask, NO_SKEW_TEST)
    assert len(ref) > 500 and len(new) == len(ref)
    assert sum(b.accepted for b in ref) > 400 and {b.reason for b in ref} > {""}   # some rejected too
    xy_ref, xy_new = np.array([(b.x, b.y) for b in ref]), np.array([(b.x, b.y) for b in new])
    assert np.abs(xy_new - xy_ref).max() < 1e-6                      # px: the same centroids
    for a, b in zip(ref, new):
        assert (a.accepted, a.reason) == (b.accepted, b.reason)
        assert (a.area, a.contrast, a.elongation, a.fill) == pytest.approx((b.area, b.contrast, b.elongation, b.fill), rel=1e-9)


def test_skew_test_loses_few_whole_dots(dense_frame) -> None:
    """Of the dots the simulator shows whole (rim unoccluded, within 75 deg of face-on), the skew test
    rejects at most 2 %."""
    gray, mask, truth = dense_frame
    without, with_skew = find_blobs(gray, mask, NO_SKEW_TEST), find_blobs(gray, mask)
    whole = np.array(truth["dots"]["full"]) & (np.array(truth["dots"]["incidence_deg"]) <= 75.0)
    d, i = cKDTree(np.array(truth["dots"]["uv"])[whole]).query([(b.x, b.y) for b in without])
    on_whole = d < 0.5
    kept = [a.accepted and not b.accepted for a, b, w in zip(without, with_skew, on_whole) if w]
    print(f"whole dots: {len(kept)}, rejected by the skew test: {sum(kept)}")
    assert len(kept) > 300 and sum(kept) <= 0.02 * len(kept), sum(kept)


def _disc_image(shapes: list[tuple[float, float, float, float, float]], bars: list[tuple[int, int, int, int]]) -> np.ndarray:
    """Bright soft-edged ellipses (cx, cy, a, b px, angle deg) added to a lit grey surface, dark bars
    (x0, y0, x1, y1) painted over the surface and the light alike (printed ink), blurred and noisy."""
    ss = 8
    h, w = 120, 120 * len(shapes)
    ys, xs = (np.mgrid[0:h * ss, 0:w * ss] + 0.5) / ss - 0.5
    light = np.zeros((h * ss, w * ss), np.float32)
    for cx, cy, a, b, ang in shapes:
        t = np.radians(ang)
        u = (xs - cx) * np.cos(t) + (ys - cy) * np.sin(t)
        v = -(xs - cx) * np.sin(t) + (ys - cy) * np.cos(t)
        light = np.maximum(light, ((u / a) ** 2 + (v / b) ** 2 <= 1).astype(np.float32))
    albedo = np.full_like(light, 150.0)
    for x0, y0, x1, y1 in bars:
        albedo[y0 * ss:y1 * ss, x0 * ss:x1 * ss] = 30.0
    img = cv2.resize(albedo * (0.6 + 0.4 * light), (w, h), interpolation=cv2.INTER_AREA)
    img = cv2.GaussianBlur(img, (0, 0), 0.7) + np.random.default_rng(0).normal(0, 1.2, (h, w))
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def test_a_dot_cut_by_a_dark_line_is_rejected_and_whole_tilted_dots_are_not() -> None:
    shapes = [(60, 60, 5, 5, 0), (180, 60, 6, 3, 30), (300, 60, 7, 2.5, -65), (420, 60, 6, 6, 0), (540, 60, 6, 4, 80)]
    # a printed line over the right third of the 4th dot, and one beside the 5th that does not touch it
    img = _disc_image(shapes, [(423, 0, 429, 120), (552, 0, 557, 120)])
    blobs = {round(b.x / 120 - 0.5): b for b in find_blobs(img)}
    for k in (0, 1, 2, 4):
        b = blobs[k]
        assert b.accepted, (k, b)
        assert np.hypot(b.x - shapes[k][0], b.y - shapes[k][1]) < 0.1
    cut = blobs[3]
    assert not cut.accepted and "whole ellipse" in cut.reason
    assert cut.x < shapes[3][0] - 0.5      # its centroid would have been biased towards the lit part
