"""The synthetic camera: its truth is self-consistent and the frames show what the truth says."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from cellctl.photogrammetry.boards import load_board
from cellctl.photogrammetry.plate import default_plate, load_plate
from simulators.camera.poses import default_camera
from simulators.camera.raster import Pose, RayMap
from simulators.camera.render import Optics, build_scene, render_view
from simulators.camera.scenes import SCENES, make_scene


def test_session_files_and_truth_keys(saddle_session, truth_of) -> None:
    truth = truth_of(saddle_session)
    for key in ("K", "dist", "image_size", "views", "dots", "markers"):
        assert key in truth
    assert truth["image_size"] == [1536, 1024] and len(truth["views"]) == 3
    for v in truth["views"]:
        img = cv2.imread(str(saddle_session / v["frame"]), cv2.IMREAD_GRAYSCALE)
        assert img.shape == (1024, 1536)
    plate = load_plate(saddle_session / "plate.json")
    assert plate.marker_ids() == sorted(int(k) for k in truth["markers"])
    board = load_board(saddle_session / "calibration" / "board.json")
    assert board.pattern == "charuco"
    assert len(list((saddle_session / "calibration").glob("calib_*.png"))) == 8


def test_truth_image_positions_are_projections_of_the_3d_truth(saddle_session, truth_of) -> None:
    truth = truth_of(saddle_session)
    K, dist = np.array(truth["K"]), np.array(truth["dist"])
    dots = np.array(truth["dots"])
    for v in truth["views"]:
        R, t = np.array(v["R"]), np.array(v["t"])
        assert np.allclose(cv2.Rodrigues(np.array(v["rvec"]))[0], R)
        ids = v["dots"]["ids"]
        uv, _ = cv2.projectPoints(dots[ids], np.array(v["rvec"]), t, K, dist)
        assert np.allclose(uv.reshape(-1, 2), v["dots"]["uv"], atol=1e-4)
        assert len(ids) >= 30 and len(v["markers"]) >= 8
        # all poses are about a metre away and look down at the plate
        centre = -R.T @ t
        assert 850 < np.linalg.norm(centre - [0, 0, 60]) < 1150 and centre[2] > 400


def test_surface_dots_lie_on_the_surface_and_form_the_projected_grid(saddle_session, truth_of) -> None:
    truth = truth_of(saddle_session)
    surf = make_scene("saddle")
    dots = np.array(truth["dots"])
    on = np.array(truth["dot_on"])
    s = dots[on == "surface"]
    assert len(s) >= 25
    assert np.allclose(s[:, 2], surf.f(s[:, 0], s[:, 1]))
    assert np.allclose(dots[on == "plate", 2], 0)
    assert np.allclose((dots[:, :2] - 25) % 50, 0)  # 5 cm grid, off the 10 cm plate lines


def test_frames_are_bright_where_the_truth_puts_dots_and_markers(saddle_session, truth_of) -> None:
    truth = truth_of(saddle_session)
    for v in truth["views"]:
        img = cv2.imread(str(saddle_session / v["frame"]), cv2.IMREAD_GRAYSCALE).astype(float)
        for (u, w), full in zip(v["dots"]["uv"], v["dots"]["full"]):
            if full:
                centre = img[int(round(w)) - 1:int(round(w)) + 2, int(round(u)) - 1:int(round(u)) + 2].mean()
                ring = np.median(img[int(round(w)) - 12:int(round(w)) + 13, int(round(u)) - 12:int(round(u)) + 13])
                assert centre > ring + 20, (v["frame"], u, w)


@pytest.mark.parametrize("name", sorted(set(SCENES) - {"saddle"}))
def test_every_scene_renders_with_visible_dots(name: str) -> None:
    cam = default_camera((768, 512))
    rays = RayMap.build(cam)
    scene = build_scene(name, default_plate())
    from simulators.camera.poses import look_at
    from simulators.camera.visibility import view_truth

    pose = look_at(np.array([600.0, -300.0, 800.0]), np.array([0.0, 0.0, 60.0]))
    r = render_view(scene, rays, pose, np.random.default_rng(0))
    vt = view_truth(scene, cam, pose, r)
    on = np.array(scene.dot_on)
    assert (on == "surface").sum() >= 20
    seen = np.array(vt["dots"]["ids"])
    assert len(seen) > 0.5 * len(scene.dot_points) and (on[seen] == "surface").sum() >= 15
    assert (r.what == 1).sum() > 5000  # the object covers a good part of the frame


def test_self_occlusion_hides_dots_behind_the_object() -> None:
    """From a low side view the far plate dots are hidden by the object; truth must say so."""
    cam = default_camera((768, 512))
    rays = RayMap.build(cam)
    scene = build_scene("cylinder", default_plate())
    from simulators.camera.poses import look_at
    from simulators.camera.visibility import view_truth

    pose = look_at(np.array([-900.0, 0.0, 250.0]), np.array([0.0, 0.0, 50.0]))
    r = render_view(scene, rays, pose, np.random.default_rng(0), optics=Optics(0, 0, 0, 0))
    vt = view_truth(scene, cam, pose, r)
    seen = set(vt["dots"]["ids"])
    far_plate = [i for i, (p, k) in enumerate(zip(scene.dot_points, scene.dot_on)) if k == "plate" and p[0] > 150]
    near_plate = [i for i, (p, k) in enumerate(zip(scene.dot_points, scene.dot_on)) if k == "plate" and p[0] < -150]
    assert far_plate and not seen & set(far_plate)
    assert len(seen & set(near_plate)) >= len(near_plate) // 2
    # and the pixel at a hidden dot's projection shows the object, not the plate
    uv = cam.project(scene.dot_points[far_plate], pose.rvec, pose.t)
    inside = (uv[:, 0] > 0) & (uv[:, 0] < 767) & (uv[:, 1] > 0) & (uv[:, 1] < 511)
    assert inside.any()
    what = r.what[np.round(uv[inside, 1]).astype(int), np.round(uv[inside, 0]).astype(int)]
    assert (what > 0).all()


def test_spurious_blobs_are_recorded_and_drawn(spurious_session, truth_of) -> None:
    truth = truth_of(spurious_session)
    for v in truth["views"]:
        blobs = v["spurious"]
        assert len(blobs) >= 0.2 * len(v["dots"]["ids"])
        assert {"speck", "streak", "ring", "large", "faint"} <= {b["kind"] for b in blobs}
    # drawn where recorded: the same noise-free view with and without blobs differs there
    cam = default_camera((768, 512))
    rays = RayMap.build(cam)
    scene = build_scene("saddle", default_plate())
    from simulators.camera.poses import look_at

    pose = look_at(np.array([500.0, -500.0, 700.0]), np.array([0.0, 0.0, 60.0]))
    quiet = Optics(0, 0, 0, 0)
    uv = cam.project(scene.dot_points, pose.rvec, pose.t)
    plain = render_view(scene, rays, pose, np.random.default_rng(0), optics=quiet).image.astype(float)
    noisy = render_view(scene, rays, pose, np.random.default_rng(0), optics=quiet, spurious=12, avoid_uv=uv,
                        blob_radius_px=4.0)
    diff = noisy.image.astype(float) - plain
    assert len(noisy.spurious) == 12
    for b in noisy.spurious:
        u, w = (int(round(c)) for c in b["uv"])
        if b["kind"] in ("speck", "large", "streak"):
            assert diff[w, u] > 30, b
        elif b["kind"] == "faint":
            assert 5 < diff[w, u] < 15, b
    mask = np.zeros(diff.shape, bool)
    for b in noisy.spurious:
        u, w = (int(round(c)) for c in b["uv"])
        mask[max(w - 25, 0):w + 26, max(u - 25, 0):u + 26] = True
    assert np.abs(diff[~mask]).max() == 0  # nothing else changed


def test_noise_and_seed_reproducibility(tmp_path) -> None:
    from simulators.camera.simulator import SimSettings, simulate

    a = simulate(tmp_path / "a", SimSettings(views=1, seed=5, resolution=(512, 340), calib_views=0))
    b = simulate(tmp_path / "b", SimSettings(views=1, seed=5, resolution=(512, 340), calib_views=0))
    ia = cv2.imread(str(tmp_path / "a" / "view_000.png"))
    ib = cv2.imread(str(tmp_path / "b" / "view_000.png"))
    assert np.array_equal(ia, ib) and a["views"][0]["t"] == b["views"][0]["t"]
    json.dumps(a)  # the truth document is plain JSON


def test_network_is_convergent_at_about_a_metre() -> None:
    """Every view of a 24-view session has partners whose rays meet its own at 40-90 deg."""
    from simulators.camera.poses import convergent_poses

    poses = convergent_poses(24, np.random.default_rng(0))
    target = np.array([0.0, 0.0, 60.0])
    dirs = np.array([(p.centre - target) / np.linalg.norm(p.centre - target) for p in poses])
    dist = np.array([np.linalg.norm(p.centre - target) for p in poses])
    assert np.all((dist > 900) & (dist < 1100))
    ang = np.degrees(np.arccos(np.clip(dirs @ dirs.T, -1, 1)))
    partners = ((ang >= 40) & (ang <= 90)).sum(axis=1)
    assert partners.min() >= 6
    # and every camera looks at the object: the target projects near the image centre
    cam = default_camera((1536, 1024))
    uv = np.array([cam.project(target[None], p.rvec, p.t)[0] for p in poses])
    assert np.all(np.abs(uv - [768, 512]) < [200, 150])


def test_frames_rendered_in_worker_processes_are_the_sequential_frames(tmp_path) -> None:
    """The noise and the spurious blobs are drawn in view order in the parent, so ``jobs`` changes nothing."""
    from simulators.camera.simulator import SimSettings, simulate

    kw = dict(scene="sculpture", views=2, seed=4, resolution=(640, 480), calib_views=0, spurious=0.3)
    one = simulate(tmp_path / "one", SimSettings(jobs=1, **kw))
    two = simulate(tmp_path / "two", SimSettings(jobs=2, **kw))
    for a, b in zip(one["views"], two["views"]):
        assert a == b
        fa = cv2.imread(str(tmp_path / "one" / a["frame"]), cv2.IMREAD_GRAYSCALE)
        fb = cv2.imread(str(tmp_path / "two" / b["frame"]), cv2.IMREAD_GRAYSCALE)
        assert fa is not None and np.array_equal(fa, fb)
    assert sum(len(v["spurious"]) for v in one["views"]) > 0
