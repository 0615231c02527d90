"""Base plate and camera model: geometry, file round trips and bad files."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from cellctl.errors import CaptureError
from cellctl.photogrammetry.camera_model import CameraModel, load_camera, save_camera
from cellctl.photogrammetry.plate import default_plate, load_plate, save_plate


def test_default_plate_markers_sit_in_grid_cells_clear_of_the_object_area() -> None:
    plate = default_plate()
    assert len(plate.markers) == 48 and plate.grid_pitch == 100.0
    for corners in plate.markers.values():
        assert corners.shape == (4, 3) and np.all(corners[:, 2] == 0)
        side = np.linalg.norm(np.diff(np.vstack([corners, corners[:1]]), axis=0), axis=1)
        assert np.allclose(side, plate.marker_size)
        # ArUco order seen from above: top-left (-x, +y), top-right, bottom-right, bottom-left
        assert corners[0, 0] < corners[1, 0] and corners[0, 1] > corners[3, 1]
        assert np.abs(corners[:, :2]).max() > 200 - 1e-9
        c = corners.mean(axis=0)
        assert np.allclose((c[:2] - 50) % 100, 0)  # centred in a 10 cm grid cell


def test_plate_json_round_trip(tmp_path) -> None:
    plate = default_plate()
    save_plate(plate, tmp_path / "plate.json")
    back = load_plate(tmp_path / "plate.json")
    assert back.dictionary == plate.dictionary and back.marker_ids() == plate.marker_ids()
    assert np.allclose(back.corners_array(), plate.corners_array())


@pytest.mark.parametrize("text", ["{", '{"markers": {}}', '{"dictionary": "DICT_9X9", "marker_size_mm": 5, "markers": {}}'])
def test_bad_plate_json_names_the_file(tmp_path, text: str) -> None:
    path = tmp_path / "plate.json"
    path.write_text(text)
    with pytest.raises(CaptureError, match="plate.json"):
        load_plate(path)


def test_camera_json_round_trip_and_projection_inverse(tmp_path) -> None:
    K = np.array([[1450.0, 0, 770.0], [0, 1452.0, 510.0], [0, 0, 1]])
    cam = CameraModel(K, [-0.11, 0.09, 0.0006, -0.0004, -0.02], (1536, 1024), 0.12, {"a.png": 0.1})
    save_camera(cam, tmp_path / "camera.json")
    doc = json.loads((tmp_path / "camera.json").read_text())
    assert {"K", "dist", "image_size", "rms_px", "per_view_errors"} <= set(doc)
    back = load_camera(tmp_path / "camera.json")
    assert np.allclose(back.K, K) and np.allclose(back.dist, cam.dist) and back.image_size == (1536, 1024)
    pts = np.random.default_rng(0).uniform([-300, -200, 800], [300, 200, 1200], (50, 3))
    uv = back.project(pts, np.zeros(3), np.zeros(3))
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, cam.dist)
    assert np.allclose(uv, ref.reshape(-1, 2))
    xn = back.undistort(uv)
    assert np.allclose(xn, pts[:, :2] / pts[:, 2:], atol=1e-7)


def test_scaled_camera_keeps_the_field_of_view() -> None:
    cam = CameraModel(np.array([[2900.0, 0, 1543.0], [0, 2900.0, 1018.0], [0, 0, 1]]), np.zeros(5), (3072, 2048))
    half = cam.scaled((1536, 1024))
    ray = np.array([[100.0, -50.0, 1000.0]])
    assert np.allclose(half.project(ray, np.zeros(3), np.zeros(3)) + 0.5,
                       (cam.project(ray, np.zeros(3), np.zeros(3)) + 0.5) / 2)


@pytest.mark.parametrize("doc,match", [({"K": [[1, 0], [0, 1]], "dist": [0] * 5, "image_size": [10, 10]}, "shape"),
                                       ({"K": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "dist": [0, 0], "image_size": [9, 9]}, "coefficients"),
                                       ({"dist": [0] * 5}, "K")])
def test_bad_camera_json(tmp_path, doc: dict, match: str) -> None:
    path = tmp_path / "camera.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(CaptureError, match=match):
        load_camera(path)
    with pytest.raises(CaptureError, match="not found"):
        load_camera(tmp_path / "missing.json")
