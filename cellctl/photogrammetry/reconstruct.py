"""Reconstruction core: per-view detections -> oriented, bundle-adjusted 3D dots in the base frame.

Pure: takes detections (coded-target corners and dot centroids, px) and the camera and plate
descriptions; returns a :class:`Model`. Steps: PnP pose per view from its coded targets;
network check; dot matching across views (:mod:`matching`); linear triangulation; bundle
adjustment over all views with the plate's marker centres as fixed control points (datum and
scale, mm, base-plate frame) weighted by their measured precision, with outlier rejection
and the groups' variance components (:mod:`rejection`); then a second adjustment with the dot
centroids' perspective offsets taken off and each dot observation weighted by its
foreshortening (:mod:`dot_bias`); per-point precision from the covariance (:mod:`precision`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from cellctl.errors import CaptureError, GeometryError
from cellctl.photogrammetry.ba import BAProblem, BAResult
from cellctl.photogrammetry.camera_model import CameraModel
from cellctl.photogrammetry.dot_bias import (centroid_offsets, dot_radius, foreshortening_precisions, image_areas,
                                             local_surfaces)
from cellctl.photogrammetry.matching import MatchSettings, Tracks, ViewDots, match_dots
from cellctl.photogrammetry.orient import ViewPose, check_network, marker_centres, pose_from_markers
from cellctl.photogrammetry.plate import BasePlate
from cellctl.photogrammetry.precision import point_precision
from cellctl.photogrammetry.projection import INTRINSIC_NAMES, BrownModel
from cellctl.photogrammetry.rejection import RejectionSettings, solve_with_rejection
from cellctl.photogrammetry.rotation import rotation_matrices

log = logging.getLogger(__name__)


@dataclass
class ViewDetections:
    """What one frame shows: coded targets id -> (4, 2) corners px, dot centroids (N, 2) px and,
    when the detector gave them, the dots' half-maximum areas (N,) px^2 (for their size in mm)."""

    name: str
    markers: dict[int, np.ndarray]
    dots: np.ndarray
    dot_area: np.ndarray | None = None


@dataclass(frozen=True)
class ReconSettings:
    """min_markers: coded targets a view needs for its pose; min_views: oriented views needed;
    refine: intrinsics refined in the adjustment (names from ``INTRINSIC_NAMES``); reject_k:
    outlier threshold in robust standard deviations; reject_floor_px: never reject below this
    residual px; sigma_dot_px / sigma_control_px: starting precisions of the observations
    (re-estimated from the residuals); keep_fraction: a point is dropped when outlier rejection
    leaves fewer than this fraction of its observations (a dot cut by an edge or partly hidden);
    match: dot-matching tolerances; dot_radius_mm: radius of the projected dots (a disc in the plate's
    x, y), for the perspective correction of their centroids (:mod:`dot_bias`): None (default) = measured
    from the dots' image areas (no correction when the detections carry none), 0 = no correction."""

    min_markers: int = 4
    min_views: int = 3
    refine: tuple[str, ...] = ()
    reject_k: float = 4.0
    reject_floor_px: float = 0.08
    sigma_dot_px: float = 0.05
    sigma_control_px: float = 0.15
    rounds: int = 6
    keep_fraction: float = 0.6
    match: MatchSettings = MatchSettings()
    dot_radius_mm: float | None = None


@dataclass
class Model:
    """Result: points mm (base frame), their standard deviations mm, poses, residuals px."""

    points: np.ndarray                 # (n, 3) mm
    sigma: np.ndarray                  # (n, 3) mm, one standard deviation per axis
    n_views: np.ndarray                # (n,) observations kept per point
    poses: list[ViewPose]              # adjusted poses of the oriented views
    intrinsics: np.ndarray             # (9,) fx fy cx cy k1 k2 p1 p2 k3 after the adjustment
    obs_view: np.ndarray               # dot observations kept: view index into poses
    obs_point: np.ndarray
    residuals: np.ndarray              # (N, 2) px of the kept dot observations
    control_view: np.ndarray           # control (marker-centre) observations: view index
    control_residuals: np.ndarray      # (M, 2) px
    excluded: dict[str, str] = field(default_factory=dict)   # frame -> why it was not used
    stats: dict = field(default_factory=dict)


def _intrinsics(cam: CameraModel) -> np.ndarray:
    d = cam.dist
    return np.array([cam.fx, cam.fy, cam.cx, cam.cy, d[0], d[1], d[2], d[3], d[4]])


def orient_views(dets: list[ViewDetections], cam: CameraModel, plate: BasePlate,
                 s: ReconSettings) -> tuple[list[ViewPose], list[ViewDetections], dict[str, str]]:
    """PnP poses of the views that show enough coded targets; the others with the reason."""
    poses, used, excluded = [], [], {}
    for d in dets:
        try:
            poses.append(pose_from_markers(d.name, d.markers, plate, cam, s.min_markers))
            used.append(d)
        except CaptureError as err:
            excluded[d.name] = str(err)
            log.warning("not using %s", err)
    if len(poses) < s.min_views:
        bad = "; ".join(excluded.values()) or "no frames"
        raise CaptureError(f"too few views with the base plate's coded targets: {len(poses)} of {len(dets)} "
                           f"(need {s.min_views}): {bad}")
    check_network(poses, s.min_views)
    return poses, used, excluded


def reconstruct(dets: list[ViewDetections], cam: CameraModel, plate: BasePlate,
                settings: ReconSettings = ReconSettings()) -> Model:
    """Reconstruct the dots seen in ``dets``; CaptureError / GeometryError naming frames on bad input."""
    s = settings
    t0 = time.perf_counter()
    stats: dict = {}
    poses, used, excluded = orient_views(dets, cam, plate, s)
    stats["orient_s"] = time.perf_counter() - t0
    # matching on the PnP poses
    t1 = time.perf_counter()
    views, areas = [], []
    for p, d in zip(poses, used):
        rmat = _rodrigues(p.rvec)
        dots = np.asarray(d.dots, float).reshape(-1, 2)
        views.append(ViewDots(rmat, p.tvec, dots, cam.undistort(dots)))
        areas.append(None if d.dot_area is None else np.asarray(d.dot_area, float).reshape(-1))
    tracks = match_dots(views, cam, settings=s.match)
    stats["match_s"] = time.perf_counter() - t1
    stats["dots_detected"] = int(sum(len(v.uv) for v in views))
    stats["tracks"] = int(tracks.n_points)
    if tracks.n_points == 0:
        raise GeometryError(f"no projected dot could be matched in {s.match.min_views} or more of the "
                            f"{len(poses)} oriented views ({', '.join(p.name for p in poses)})")
    # control points: the centres of every plate marker
    ids = plate.marker_ids()
    ctrl_xyz = np.array([plate.markers[i].mean(axis=0) for i in ids])
    index = {m: k for k, m in enumerate(ids)}
    cv, cp, cuv = [], [], []
    for vi, d in enumerate(used):
        mids = [m for m in sorted(d.markers) if m in index]
        if mids:
            cuv.append(marker_centres(np.array([d.markers[m] for m in mids]), cam))
            cv += [vi] * len(mids)
            cp += [index[m] for m in mids]
    cv_a, cp_a, cuv_a = np.array(cv, np.intp), np.array(cp, np.intp), np.vstack(cuv)
    dot_uv = np.array([views[v].uv[k] for v, k in zip(tracks.obs_view.tolist(), tracks.obs_dot.tolist())]).reshape(-1, 2)
    t2 = time.perf_counter()
    result, keep_dot, keep_ctrl, prob, sig = _adjust(poses, tracks, dot_uv, cv_a, cp_a, cuv_a, ctrl_xyz, cam, s, stats)
    n_pts = tracks.n_points
    obs_area = (np.array([areas[v][k] for v, k in zip(tracks.obs_view.tolist(), tracks.obs_dot.tolist())])
                if all(a is not None for a in areas) else None)
    # second adjustment: perspective-correct centres (each centroid's predicted offset taken off)
    # and each dot observation weighted by how foreshortened the dot is in its view
    pts = result.points[:n_pts]
    surf = local_surfaces(pts)
    offsets, radius = _dot_corrections(result, tracks, surf, obs_area, keep_dot, s.dot_radius_mm)
    stats["dot_radius_mm"] = radius
    if offsets is not None:
        dot_uv = dot_uv - offsets
    rel = foreshortening_precisions(pts, surf, result.cams[:, :3], result.cams[:, 3:], tracks.obs_view,
                                    tracks.obs_point)
    result, keep_dot, keep_ctrl, prob, sig = _adjust(poses, tracks, dot_uv, cv_a, cp_a, cuv_a, ctrl_xyz, cam, s,
                                                     stats, rel)
    stats["adjust_s"] = time.perf_counter() - t2
    n = tracks.n_points
    counts = np.bincount(tracks.obs_point[keep_dot], minlength=n)
    good = counts >= 2
    sd = point_precision(prob, result)[:n]
    new_poses = [ViewPose(p.name, result.cams[i, :3].copy(), result.cams[i, 3:].copy(), p.rms_px, p.n_markers)
                 for i, p in enumerate(poses)]
    remap = -np.ones(n, np.intp)
    remap[good] = np.arange(int(good.sum()))
    k = int(keep_dot.sum())
    dot_res, ctrl_res = result.residuals[:k], result.residuals[k:]
    kept_pt = tracks.obs_point[keep_dot]
    in_good = good[kept_pt]
    stats.update({"points": int(good.sum()), "sigma_dot_px": sig[0], "sigma_control_px": sig[1],
                  "total_s": time.perf_counter() - t0})
    return Model(points=result.points[:n][good], sigma=sd[good], n_views=counts[good], poses=new_poses,
                 intrinsics=result.intrinsics, obs_view=tracks.obs_view[keep_dot][in_good],
                 obs_point=remap[kept_pt[in_good]], residuals=dot_res[in_good], control_view=cv_a[keep_ctrl],
                 control_residuals=ctrl_res, excluded=excluded, stats=stats)


def _dot_corrections(result: BAResult, tracks: Tracks, surf: np.ndarray, obs_area: np.ndarray | None,
                     keep: np.ndarray, radius_mm: float | None) -> tuple[np.ndarray | None, float | None]:
    """Predicted image centroid minus image of the centre (N, 2) px of every dot observation, and the
    dots' radius mm used: ``radius_mm``, or (None) measured from the kept observations' half-maximum
    areas ``obs_area`` px^2; ``surf`` the points' local surfaces.  (None, None) without a radius."""
    if radius_mm is not None and radius_mm <= 0:
        return None, None
    if radius_mm is None and (obs_area is None or not keep.any()):
        return None, None
    pts = result.points[:tracks.n_points]
    f = result.intrinsics
    K = np.array([[f[0], 0.0, f[2]], [0.0, f[1], f[3]], [0.0, 0.0, 1.0]])
    geom = (result.cams[:, :3], result.cams[:, 3:], K, np.asarray(f[4:9]))
    if radius_mm is None:
        assert obs_area is not None
        unit = image_areas(pts, surf, 1.0, *geom, tracks.obs_view[keep], tracks.obs_point[keep], n_rho=3, n_theta=12)
        radius_mm = dot_radius(obs_area[keep], unit)
        if radius_mm is None:
            return None, None
    return centroid_offsets(pts, surf, radius_mm, *geom, tracks.obs_view, tracks.obs_point), radius_mm


def _rodrigues(rvec: np.ndarray) -> np.ndarray:
    return rotation_matrices(np.asarray(rvec, float).reshape(1, 3))[0]


def _adjust(poses: list[ViewPose], tracks: Tracks, dot_uv: np.ndarray, cv: np.ndarray, cp: np.ndarray,
            cuv: np.ndarray, ctrl_xyz: np.ndarray, cam: CameraModel, s: ReconSettings,
            stats: dict, rel: np.ndarray | None = None) -> tuple[BAResult, np.ndarray, np.ndarray, BAProblem,
                                                                 tuple[float, float]]:
    """Bundle adjustment with outlier rejection and re-estimated observation precisions.

    dot_uv (N, 2) px: the tracks' observations; cv, cp, cuv: control observations (view, control
    point, px); ctrl_xyz (M, 3) mm. Returns the final result, the kept dot and control masks, the
    final problem and the estimated precisions (dot, control) px; ``rel`` (N,) the dot observations'
    relative precisions (the group's scale is estimated).
    """
    n = tracks.n_points
    nd = len(dot_uv)
    cams = np.array([np.r_[p.rvec, p.tvec] for p in poses])
    pts = np.vstack([tracks.points, ctrl_xyz])
    fixed = np.r_[np.zeros(n, bool), np.ones(len(ctrl_xyz), bool)]
    prob = BAProblem(BrownModel(), cams, pts, np.r_[tracks.obs_view, cv], np.r_[tracks.obs_point, n + cp],
                     np.vstack([dot_uv, cuv]), intrinsics=_intrinsics(cam), refine=tuple(s.refine), fixed_points=fixed,
                     obs_sigma=np.r_[s.sigma_dot_px * (np.ones(nd) if rel is None else rel),
                                     np.full(len(cuv), s.sigma_control_px)])
    groups = np.r_[np.zeros(nd, np.intp), np.ones(len(cuv), np.intp)]   # dots, control targets
    out = solve_with_rejection(prob, groups, RejectionSettings(k=s.reject_k, floor_px=s.reject_floor_px,
                                                               rounds=s.rounds, keep_fraction=s.keep_fraction))
    result = out.result
    stats.update({"rejected_observations": out.rejected, "ba_rounds": out.rounds,
                  "dropped_unstable_points": out.unstable_points, "dropped_points": out.dropped_points,
                  "ba_final_cost": result.final_cost, "ba_termination": result.termination,
                  "intrinsics_refined": list(s.refine)})
    return result, out.keep[:nd], out.keep[nd:], out.problem, (float(out.sigma[0]), float(out.sigma[1]))


__all__ = ["ViewDetections", "ReconSettings", "Model", "reconstruct", "orient_views", "INTRINSIC_NAMES"]
