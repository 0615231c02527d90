"""Honest precision: redundancy numbers, variance components, and the coverage of the reported
95 % intervals on a capture rendered by the synthetic camera (truth from the simulator)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cellctl.photogrammetry.ba import BAProblem, solve
from cellctl.photogrammetry.camera_model import CameraModel
from cellctl.photogrammetry.projection import BrownModel
from cellctl.photogrammetry.precision import group_redundancy, redundancy
from cellctl.photogrammetry.rejection import RejectionSettings, solve_with_rejection

Z95 = 1.959964


def test_redundancy_numbers_equal_the_dense_hat_matrix(make_scene):
    sc = make_scene(n_cams=5, n_points=25, noise_px=0.2, seed=2)
    fixed = np.zeros(len(sc.points), bool)
    fixed[:6] = True
    sigma = 0.2 * (1 + np.arange(len(sc.uv)) % 3)
    prob = BAProblem(BrownModel(), sc.cams, sc.points.copy(), sc.obs_cam, sc.obs_pt, sc.uv, intrinsics=sc.intrinsics,
                     fixed_points=fixed, obs_sigma=sigma)
    res = solve(prob)
    red = redundancy(prob, res)
    # outside the code under test: the weighted Jacobian by finite differences, r_i = 2 - tr(H_ii)
    model = BrownModel()

    def weighted(x: np.ndarray) -> np.ndarray:
        cams = x[:sc.cams.size].reshape(sc.cams.shape)
        pts = res.points.copy()
        pts[~fixed] = x[sc.cams.size:].reshape(-1, 3)
        return ((model.project(cams, res.intrinsics, sc.obs_cam, pts[sc.obs_pt]) - sc.uv) / sigma[:, None]).ravel()

    x0 = np.r_[res.cams.ravel(), res.points[~fixed].ravel()]
    f0 = weighted(x0)
    jac = np.empty((len(f0), len(x0)))
    for k in range(len(x0)):
        x = x0.copy()
        x[k] += 1e-6
        jac[:, k] = (weighted(x) - f0) / 1e-6
    hat = jac @ np.linalg.solve(jac.T @ jac, jac.T)
    assert np.abs(red - (2.0 - np.diag(hat).reshape(-1, 2).sum(axis=1))).max() < 1e-5
    assert red.sum() == pytest.approx(2 * len(sc.uv) - len(x0), abs=1e-6)
    # group sums: the shortcut (control observations only, the rest from the total) and the mixed case
    ctrl = fixed[sc.obs_pt].astype(int)
    assert group_redundancy(prob, res, ctrl) == pytest.approx(np.bincount(ctrl, weights=red), abs=1e-6)
    mixed = ctrl.copy()
    mixed[::5] = 2
    assert group_redundancy(prob, res, mixed) == pytest.approx(np.bincount(mixed, weights=red), abs=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_variance_components_recover_both_group_precisions(make_scene, seed):
    """Free points seen at 0.1 px and a few control points at 0.3 px: the robust spread of the
    residuals understates both (the adjustment absorbs part of the error, most of the control's);
    the variance-component estimate finds them."""
    sc = make_scene(n_cams=8, n_points=60, noise_px=0.0, seed=seed)
    rng = np.random.default_rng(seed + 10)
    fixed = np.zeros(len(sc.points), bool)
    fixed[:8] = True
    ctrl = fixed[sc.obs_pt]
    true_sigma = np.where(ctrl, 0.3, 0.1)
    uv = sc.uv + rng.normal(0, 1, sc.uv.shape) * true_sigma[:, None]
    cams = sc.cams + np.hstack([rng.normal(0, 0.003, (8, 3)), rng.normal(0, 2, (8, 3))])
    pts = sc.points + rng.normal(0, 1, sc.points.shape)
    pts[fixed] = sc.points[fixed]
    prob = BAProblem(BrownModel(), cams, pts, sc.obs_cam, sc.obs_pt, uv, intrinsics=sc.intrinsics, fixed_points=fixed,
                     obs_sigma=np.where(ctrl, 0.15, 0.05))
    mad = solve_with_rejection(prob, ctrl.astype(int), RejectionSettings(vce_rounds=0, floor_px=2.0)).sigma
    vce = solve_with_rejection(prob, ctrl.astype(int), RejectionSettings(floor_px=2.0)).sigma
    assert mad[0] < 0.093                                   # what the robust spread alone says
    assert vce == pytest.approx([0.1, 0.3], rel=0.1)


def _look_at(eye: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rvec, tvec) of a camera at ``eye`` mm looking at the origin (world -> camera)."""
    import cv2

    z = -eye / np.linalg.norm(eye)
    x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    r = np.stack([x, np.cross(z, x), z])
    return cv2.Rodrigues(r)[0].ravel(), -r @ eye


def test_foreshortening_precision_of_a_dot_seen_at_60_degrees():
    from cellctl.photogrammetry.dot_bias import foreshortening_precisions, local_surfaces

    # a flat grid of dots on z = 0 and a camera 60 deg from the normal, 45 deg from the normal, overhead
    g = np.arange(-100.0, 101.0, 50.0)
    pts = np.array([(x, y, 0.0) for x in g for y in g])
    surf = local_surfaces(pts + [0.0, 0.0, 10.0])          # off the plate, so fitted: a plane
    eyes = [np.array([0.0, -1000 * np.sin(a), 1000 * np.cos(a)]) for a in np.radians([60.0, 45.0, 0.01])]
    cams = [_look_at(e) for e in eyes]
    centre = len(pts) // 2
    rel = foreshortening_precisions(pts, surf, np.array([c[0] for c in cams]), np.array([c[1] for c in cams]),
                                    np.array([0, 1, 2]), np.array([centre] * 3))
    for r, a in zip(rel, np.radians([60.0, 45.0, 0.0])):
        assert r == pytest.approx(np.sqrt((1 / np.cos(a) + np.cos(a)) / 2), rel=1e-4)


@pytest.fixture(scope="module")
def capture(tmp_path_factory) -> tuple[Path, dict, CameraModel]:
    from simulators.camera.simulator import SimSettings, simulate

    out = tmp_path_factory.mktemp("coverage") / "sphere"
    truth = simulate(out, SimSettings(scene="sphere", views=8, seed=7, resolution=(1536, 1024), calib_views=0))
    return out, truth, CameraModel(np.array(truth["K"]), np.array(truth["dist"]), tuple(truth["image_size"]))


def test_marker_centres_carry_no_lens_magnification(capture):
    """Coded-target edges bent by the lens: fitted straight in the distorted image they put every
    marker centre outwards in proportion to its distance from the image centre; fitted in the
    undistorted image (camera known) they do not."""
    import cv2

    from cellctl.photogrammetry.detect import detect_markers
    from cellctl.photogrammetry.orient import marker_centres
    from cellctl.photogrammetry.plate import load_plate

    folder, truth, cam = capture
    plate = load_plate(folder / "plate.json")
    slopes = {}
    for label, camera in (("plain", None), ("camera", cam)):
        err, pos = [], []
        for view in truth["views"][:3]:
            gray = cv2.imread(str(folder / view["frame"]), cv2.IMREAD_GRAYSCALE)
            found = detect_markers(gray, plate, camera=camera)
            ids = sorted(found)
            got = marker_centres(np.array([found[i] for i in ids]), cam)
            true = cam.project(np.array([plate.markers[i].mean(axis=0) for i in ids]), np.array(view["rvec"]),
                               np.array(view["t"]))
            err.append(got - true)
            pos.append(true - [cam.cx, cam.cy])
        e, p = np.vstack(err), np.vstack(pos)
        slopes[label] = (e * p).sum() / (p * p).sum()     # least-squares magnification, px per px
    assert slopes["plain"] > 2.5e-5
    assert abs(slopes["camera"]) < 1e-5


def test_reported_95_percent_intervals_cover_the_true_errors(capture):
    from cellctl.commands.reconstruct import detect_all
    from cellctl.photogrammetry.plate import load_plate
    from cellctl.photogrammetry.reconstruct import ReconSettings, reconstruct

    folder, truth, cam = capture
    plate = load_plate(folder / "plate.json")
    dets, _, _ = detect_all(folder, cam, plate)
    model = reconstruct(dets, cam, plate, ReconSettings(dot_radius_mm=truth["dot_radius_mm"]))
    true = np.asarray(truth["dots"], float)
    d = np.linalg.norm(model.points[:, None] - true[None], axis=2)
    j = d.argmin(axis=1)
    ok = d[np.arange(len(j)), j] < 3.0
    assert ok.sum() >= 55
    # the dots' radius measured from their image areas (the half-maximum region: a little inside the rim)
    assert model.stats["dot_radius_mm"] == pytest.approx(truth["dot_radius_mm"], rel=0.05)
    inside = np.abs(model.points[ok] - true[j[ok]]) <= Z95 * model.sigma[ok]
    cover = inside.mean(axis=0)
    assert np.all(cover >= 0.84), cover                     # each axis (~60 points: binomial sd 0.03)
    assert 0.90 <= inside.mean() <= 0.99, cover
