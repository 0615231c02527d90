"""Matching and reconstruction on synthetic detections (projected truth plus noise, no rendering)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from cellctl.errors import CaptureError, GeometryError
from cellctl.photogrammetry.matching import MatchSettings, ViewDots, match_dots
from cellctl.photogrammetry.orient import marker_centres, pose_from_markers
from cellctl.photogrammetry.reconstruct import ReconSettings, ViewDetections, reconstruct
from cellctl.photogrammetry.rotation import rotation_matrices


def errors(model, truth):
    d, idx = cKDTree(truth).query(model.points)
    return d, idx


def test_marker_centre_is_the_projected_centre(make_cell):
    cell = make_cell(n_views=2, noise_px=0.0)
    rvec, tvec = cell.poses[0]
    quads = np.array(list(cell.detections[0].markers.values()))
    ids = list(cell.detections[0].markers)
    got = marker_centres(quads, cell.camera)
    want = cell.camera.project(np.array([cell.plate.markers[i].mean(axis=0) for i in ids]), rvec, tvec)
    assert np.abs(got - want).max() < 1e-6


def test_pnp_pose_from_markers(make_cell):
    cell = make_cell(n_views=3, noise_px=0.05)
    for det, (rvec, tvec) in zip(cell.detections, cell.poses):
        pose = pose_from_markers(det.name, det.markers, cell.plate, cell.camera)
        assert np.linalg.norm(pose.tvec - tvec) < 1.0  # mm at 1 m
        assert pose.rms_px < 0.3


def test_pnp_survives_a_misread_marker(make_cell):
    cell = make_cell(n_views=1, noise_px=0.05)
    det = cell.detections[0]
    wrong = dict(det.markers)
    k = sorted(wrong)[0]
    wrong[k] = wrong[k] + np.array([40.0, -25.0])  # an id read on the wrong marker
    pose = pose_from_markers(det.name, wrong, cell.plate, cell.camera)
    assert np.linalg.norm(pose.tvec - cell.poses[0][1]) < 1.0
    assert pose.n_markers == len(wrong) - 1


@pytest.mark.parametrize("spurious,drop", [(0.0, 0.0), (0.15, 0.0), (0.1, 0.3)])
def test_matching_is_pure_and_complete(make_cell, spurious, drop):
    cell = make_cell(n_views=10, seed=2, spurious=spurious, drop=drop)
    views = []
    for det, (rvec, tvec) in zip(cell.detections, cell.poses):
        views.append(ViewDots(rotation_matrices(rvec[None])[0], tvec, det.dots, cell.camera.undistort(det.dots)))
    tracks = match_dots(views, cell.camera)
    # each observation's dot must be the projection of its track's true dot
    truth_uv = [cell.camera.project(cell.dots, r, t) for r, t in cell.poses]
    true_id = np.array([np.argmin(np.linalg.norm(truth_uv[v] - views[v].uv[d], axis=1))
                        for v, d in zip(tracks.obs_view.tolist(), tracks.obs_dot.tolist())])
    near = np.array([np.linalg.norm(truth_uv[v][t] - views[v].uv[d])
                     for v, d, t in zip(tracks.obs_view.tolist(), tracks.obs_dot.tolist(), true_id.tolist())])
    impure = 0
    for p in range(tracks.n_points):
        ids = true_id[tracks.obs_point == p]
        impure += int(np.sum(ids != np.bincount(ids).argmax()))
    assert impure == 0
    assert np.mean(near > 1.0) < 0.01  # spurious blobs stay out of the tracks
    assert len(set(true_id.tolist())) == tracks.n_points  # no dot split into two tracks
    seen = np.zeros(len(cell.dots), int)
    for k, v in enumerate(views):
        d, _ = cKDTree(v.uv).query(truth_uv[k])
        seen += d < 0.5
    assert tracks.n_points >= int((seen >= 3).sum()) - 1


def test_reconstruct_recovers_truth(make_cell):
    cell = make_cell(n_views=10, seed=1, noise_px=0.03)
    model = reconstruct(cell.detections, cell.camera, cell.plate)
    d, _ = errors(model, cell.dots)
    assert len(model.points) == len(cell.dots)
    assert d.mean() < 0.02 and d.max() < 0.06  # mm (the covariance predicts ~0.014 mm mean here)
    assert np.sqrt(np.mean(np.sum(model.residuals ** 2, axis=1))) < 0.06  # px
    # the covariance says what the error is: normalised errors of unit size on average
    _, idx = cKDTree(cell.dots).query(model.points)
    z = (model.points - cell.dots[idx]) / model.sigma
    assert 0.5 < np.sqrt(np.mean(z ** 2)) < 2.0


def test_spurious_blobs_barely_change_the_result(make_cell):
    clean = reconstruct(make_cell(seed=4).detections, make_cell(seed=4).camera, make_cell(seed=4).plate)
    dirty_cell = make_cell(seed=4, spurious=0.1)
    dirty = reconstruct(dirty_cell.detections, dirty_cell.camera, dirty_cell.plate)
    e_clean = errors(clean, dirty_cell.dots)[0]
    e_dirty = errors(dirty, dirty_cell.dots)[0]
    assert len(dirty.points) == len(clean.points)
    assert e_dirty.mean() <= 1.5 * e_clean.mean() + 1e-4


def test_refined_intrinsics_recover_a_wrong_focal_length(make_cell):
    cell = make_cell(n_views=12, seed=5)
    from cellctl.photogrammetry.camera_model import CameraModel
    k = cell.camera.K.copy()
    k[0, 0] *= 1.004
    k[1, 1] *= 1.004
    wrong = CameraModel(k, cell.camera.dist, cell.camera.image_size)
    fixed = reconstruct(cell.detections, wrong, cell.plate)
    refined = reconstruct(cell.detections, wrong, cell.plate, ReconSettings(refine=("fx", "fy", "cx", "cy")))
    assert abs(refined.intrinsics[0] - cell.camera.fx) < 0.3 * abs(k[0, 0] - cell.camera.fx)
    assert errors(refined, cell.dots)[0].mean() < errors(fixed, cell.dots)[0].mean()


def test_no_coded_targets_names_the_frames(make_cell):
    cell = make_cell(n_views=4)
    dets = [ViewDetections(d.name, {}, d.dots) if i < 2 else d for i, d in enumerate(cell.detections)]
    with pytest.raises(CaptureError) as err:
        reconstruct(dets, cell.camera, cell.plate)
    msg = str(err.value)
    assert "view_000.png" in msg and "view_001.png" in msg and "coded targets" in msg
    assert "\n" not in msg


def test_too_few_views(make_cell):
    cell = make_cell(n_views=2)
    with pytest.raises(CaptureError, match="too few views"):
        reconstruct(cell.detections, cell.camera, cell.plate)


def test_poses_on_a_line_are_refused(make_cell):
    cell = make_cell(n_views=6, line=True)
    with pytest.raises(GeometryError, match="on one line") as err:
        reconstruct(cell.detections, cell.camera, cell.plate)
    assert "view_005.png" in str(err.value)


def test_no_dots_at_all(make_cell):
    cell = make_cell(n_views=5)
    dets = [ViewDetections(d.name, d.markers, np.zeros((0, 2))) for d in cell.detections]
    with pytest.raises(GeometryError, match="no projected dot"):
        reconstruct(dets, cell.camera, cell.plate)


def test_views_from_one_place_are_refused(make_cell):
    cell = make_cell(n_views=1)
    dets = [ViewDetections(f"view_{i:03d}.png", cell.detections[0].markers, cell.detections[0].dots) for i in range(4)]
    with pytest.raises(GeometryError, match="about one place"):
        reconstruct(dets, cell.camera, cell.plate)


def test_two_views_are_enough_when_allowed(make_cell):
    cell = make_cell(n_views=8, seed=6)
    dets = [cell.detections[0], cell.detections[2]]                 # ~90 deg apart
    model = reconstruct(dets, cell.camera, cell.plate, ReconSettings(min_views=2, match=MatchSettings(min_views=2)))
    d, _ = errors(model, cell.dots)
    assert len(model.points) >= 0.5 * len(cell.dots) and d.max() < 0.2
