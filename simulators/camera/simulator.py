"""The synthetic camera: renders a capture session of the cell and writes it with its truth.

``simulate(out_dir, ...)`` writes ``view_NNN.png`` frames, ``truth.json`` (camera, poses, dots
in mm, markers, per-view visibility with true image positions px), ``plate.json`` and
``calibration/`` (ChArUco or other board frames by the same camera plus ``board.json``).
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import time
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from cellctl.fsio import atomic_write_bytes, atomic_write_text
from cellctl.photogrammetry.boards import BoardSpec, save_board
from cellctl.photogrammetry.camera_model import CameraModel
from cellctl.photogrammetry.plate import BasePlate, default_plate, save_plate
from simulators.camera.poses import board_poses, convergent_poses, default_camera
from simulators.camera.raster import Pose, RayMap, plane_hits, world_rays
from simulators.camera.render import Draws, Lighting, Optics, SceneModel, build_scene, random_draws, render_view
from simulators.camera.textures import board_texture
from simulators.camera.visibility import view_truth

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SimSettings:
    """scene name; views; seed; spurious: spurious blobs per frame as a fraction of the dots projecting into it; resolution (w, h) px;
    dot_pitch mm; dot_radius mm; calib_views (0: none); calib_pattern; fmt "png" | "jpg"; jobs: views rendered
    in that many worker processes (the frames are the same whatever the number); edge_targets: uncoded
    round targets (the dots' radius) stuck along the part's rim, centres ``edge_inset`` mm inside it
    (in base-plate x, y) at most ``edge_spacing`` mm apart (``simulators.camera.edge_targets``; off here,
    on for ``cellctl sim camera`` and job ``--sim``)."""

    scene: str = "saddle"
    views: int = 24
    seed: int = 0
    spurious: float = 0.0
    resolution: tuple[int, int] = (3072, 2048)
    dot_pitch: float = 50.0
    dot_radius: float = 2.5
    calib_views: int = 12
    calib_pattern: str = "charuco"
    fmt: str = "png"
    jobs: int = 1
    edge_targets: bool = False
    edge_inset: float | None = None        # None: :func:`edge_inset_for` the dot radius
    edge_spacing: float | None = None      # None: :func:`edge_spacing_for` the dot pitch


#: the operator's default projection at the reference resolution: a dense grid (pitch mm, dot radius mm)
#: so the surface between the dots is measured, not guessed (50 mm left ~0.3 mm of ripple in the model)
DENSE_PITCH_MM = 6.0
DENSE_RADIUS_MM = 1.3
REFERENCE_WIDTH_PX = 3072


def dense_dot_grid(resolution: tuple[int, int], pitch: float | None = None) -> tuple[float, float]:
    """Default projected grid (pitch, radius) mm for a camera of ``resolution`` (w, h) px: 6 mm / 1.3 mm
    dots at 3072 px wide (a dot ~7 px across at 1 m), coarser in proportion for smaller frames so
    a dot stays resolvable (at most 50 mm / 2.5 mm). With ``pitch`` given, only the radius is chosen
    (pitch / 4.6, at most 2.5 mm)."""
    if pitch is None:
        pitch = float(np.clip(DENSE_PITCH_MM * REFERENCE_WIDTH_PX / resolution[0], DENSE_PITCH_MM, 50.0))
    return pitch, min(2.5, pitch * DENSE_RADIUS_MM / DENSE_PITCH_MM)


def edge_inset_for(dot_radius: float) -> float:
    """Default inset (mm) of the edge targets' centres from the rim: 3 mm, or twice the target's
    radius for large targets (so that the rim cuts none and the plate beyond it stays out of its
    detection window: at 1536 px wide, 2.5 mm targets 4 mm inside the corners were not found)."""
    return max(3.0, round(2.0 * dot_radius, 2))


def edge_spacing_for(dot_pitch: float) -> float:
    """Default spacing (mm) of the edge targets along the rim: 10 mm, or 1.25 x the dot pitch for
    coarser grids (smaller frames), at most 25 mm. Chosen when, at 1536 px, targets 10 mm apart along
    the cylinder's steep sides were lost; since the row-height and rejection fixes 10 mm gives 101 of
    108 targets and a 0.055 mm rim gap there too, so the wider spacing is a margin, not a need."""
    return float(np.clip(1.25 * dot_pitch, 10.0, 25.0))


def encode(image: np.ndarray, fmt: str) -> bytes:
    """PNG (fast compression) or JPEG quality 97 bytes of ``image``."""
    if fmt == "jpg":
        ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 97])
    else:
        ok, buf = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise RuntimeError(f"could not encode a frame as {fmt}")
    return buf.tobytes()


def _pose_json(pose: Pose) -> dict:
    return {"rvec": pose.rvec.tolist(), "R": pose.R.tolist(), "t": pose.t.tolist(), "centre": pose.centre.tolist()}


def render_board_frame(spec_tex, rays: RayMap, pose: Pose, rng: np.random.Generator, optics: Optics) -> np.ndarray:
    """A frame of a flat board (world = board frame) under even light."""
    cam = rays.camera
    w, h = cam.image_size
    d = world_rays(rays, pose)
    x, y, s = plane_hits(pose.centre, d)
    tu, tv = spec_tex.texel(x, y)
    tu = np.where(s > 0, tu, -10).astype(np.float32)
    img = spec_tex.sample(tu, tv) * np.float32(0.92)
    if optics.vignetting:
        img *= 1 - np.float32(optics.vignetting) * rays.radius2()
    img = cv2.GaussianBlur(img, (0, 0), optics.blur_sigma)
    img += np.sqrt(optics.read_noise**2 + optics.shot_gain * np.maximum(img, 0)) * rng.standard_normal((h, w), dtype=np.float32)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def default_board(pattern: str) -> BoardSpec:
    """The board the simulator photographs for each calibration pattern."""
    if pattern == "charuco":
        return BoardSpec("charuco", rows=9, cols=12, square_mm=40.0, marker_mm=30.0, dictionary="DICT_5X5_100")
    if pattern == "chessboard":
        return BoardSpec("chessboard", rows=8, cols=11, square_mm=30.0)
    if pattern == "circles":
        return BoardSpec("circles", rows=7, cols=10, square_mm=40.0, marker_mm=20.0)
    return BoardSpec("acircles", rows=11, cols=4, square_mm=35.0, marker_mm=25.0)


def _board_poses_in_view(camera: CameraModel, spec: BoardSpec, n: int, rng: np.random.Generator) -> list[Pose]:
    """Board poses; for patterns that must be seen whole (all but ChArUco) the printed area is kept
    inside the frame with a margin, and the distances are scaled so the board fills a good part of it."""
    w, h = spec.extent_mm()
    if spec.pattern == "charuco":
        return board_poses(n, rng, (w, h))
    margin = spec.square_mm
    outline = np.array([[-margin, -margin, 0], [w + margin, -margin, 0], [w + margin, h + margin, 0],
                        [-margin, h + margin, 0]], float)
    iw, ih = camera.image_size
    fit = max((w + 2 * margin) / (0.75 * iw / camera.fx), (h + 2 * margin) / (0.75 * ih / camera.fy))
    out: list[Pose] = []
    for _ in range(200 * n):
        pose = board_poses(1, rng, (w, h), distance=(0.9 * fit, 1.3 * fit))[0]
        uv = camera.project(outline, pose.rvec, pose.t)
        if (uv[:, 0] > 0.02 * iw).all() and (uv[:, 0] < 0.98 * iw).all() and (uv[:, 1] > 0.02 * ih).all() \
                and (uv[:, 1] < 0.98 * ih).all():
            out.append(pose)
            if len(out) == n:
                break
    return out


def simulate_calibration(out_dir: Path, camera: CameraModel, rays: RayMap, n: int, pattern: str,
                         rng: np.random.Generator, optics: Optics, fmt: str = "png") -> dict:
    """Write ``n`` board frames and ``board.json`` into ``out_dir``; returns their truth."""
    spec = default_board(pattern)
    tex = board_texture(spec)
    poses = _board_poses_in_view(camera, spec, n, rng)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = []
    for i, pose in enumerate(poses):
        name = f"calib_{i:03d}.{fmt}"
        atomic_write_bytes(out_dir / name, encode(render_board_frame(tex, rays, pose, rng, optics), fmt))
        names.append(name)
    save_board(spec, out_dir / "board.json")
    return {"board": spec.to_json(), "frames": names, "poses": [_pose_json(p) for p in poses]}


#: what forked render workers share with the parent (set before the pool starts, read-only after)
_SHARED: dict = {}


def _render_frame(out: Path, name: str, fmt: str, pose: Pose, draws: Draws, scene: SceneModel | None = None,
                  rays: RayMap | None = None) -> dict:
    """Render, write and describe one view (in a worker: scene and rays from :data:`_SHARED`)."""
    scene = scene if scene is not None else _SHARED["scene"]
    rays = rays if rays is not None else _SHARED["rays"]
    rendered = render_view(scene, rays, pose, None, Lighting(), Optics(), draws=draws)
    atomic_write_bytes(out / name, encode(rendered.image, fmt))
    vt = view_truth(scene, rays.camera, pose, rendered)
    log.info("rendered %s: %d dots, %d markers", name, len(vt["dots"]["ids"]), len(vt["markers"]))
    return {"frame": name, **_pose_json(pose), **vt}


def simulate(out_dir: str | Path, settings: SimSettings = SimSettings(), plate: BasePlate | None = None) -> dict:
    """Render a capture session into ``out_dir``; returns the truth document (also written as truth.json)."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(settings.seed)
    plate = plate or default_plate()
    camera = default_camera(settings.resolution)
    rays = RayMap.build(camera)
    optics = Optics()
    scene = build_scene(settings.scene, plate, settings.dot_pitch, settings.dot_radius)
    target_ids, inset, spacing = np.zeros(0, int), 0.0, 0.0
    if settings.edge_targets:
        from simulators.camera.edge_targets import with_edge_targets

        inset = settings.edge_inset if settings.edge_inset is not None else edge_inset_for(settings.dot_radius)
        spacing = settings.edge_spacing if settings.edge_spacing is not None else edge_spacing_for(settings.dot_pitch)
        scene, target_ids = with_edge_targets(scene, inset, spacing)
    poses = convergent_poses(settings.views, rng)
    pool = None
    if settings.jobs > 1 and settings.views > 1 and "fork" in multiprocessing.get_all_start_methods():
        _SHARED.update(scene=scene, rays=rays)   # inherited by the forked workers, not pickled
        pool = ProcessPoolExecutor(max_workers=settings.jobs, mp_context=multiprocessing.get_context("fork"))
    views: list = []
    try:
        for i, pose in enumerate(poses):
            depth = np.linalg.norm(pose.centre - np.array([0.0, 0.0, 60.0]))
            r_px = camera.fx * settings.dot_radius / depth
            uv_all = camera.project(scene.dot_points, pose.rvec, pose.t)
            w, h = camera.image_size
            in_frame = (uv_all[:, 0] >= 0) & (uv_all[:, 0] < w) & (uv_all[:, 1] >= 0) & (uv_all[:, 1] < h)
            n_blobs = int(round(settings.spurious * int(in_frame.sum())))  # F x the dots in this frame
            # the random draws are made here, in view order, so every frame is the same however it is rendered
            draws = random_draws(rng, camera.image_size, n_blobs, uv_all, r_px)
            name = f"view_{i:03d}.{settings.fmt}"
            if pool is None:
                views.append(_render_frame(out, name, settings.fmt, pose, draws, scene, rays))
                continue
            while sum(not f.done() for f in views) >= 2 * settings.jobs:   # bounded memory: a few frames in flight
                next(f for f in views if not f.done()).result()
            views.append(pool.submit(_render_frame, out, name, settings.fmt, pose, draws))
        views = [v.result() if isinstance(v, Future) else v for v in views]
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
            _SHARED.clear()
    save_plate(plate, out / "plate.json")
    truth: dict = {
        "units": {"length": "mm", "image": "px", "angle": "rad"},
        "frame": "base plate: origin at plate centre, z = 0 on the plate, z up",
        "scene": settings.scene,
        "developable": scene.surface.developable,
        "seed": settings.seed,
        "spurious_fraction": settings.spurious,
        "image_size": list(camera.image_size),
        "K": camera.K.tolist(),
        "dist": camera.dist.tolist(),
        "dot_pitch_mm": settings.dot_pitch,
        "dot_radius_mm": settings.dot_radius,
        "dots": scene.dot_points.round(6).tolist(),
        "dot_on": scene.dot_on,
        "split_dots_xy": scene.split_dots.tolist(),
        "edge_targets": ({"ids": target_ids.tolist(), "inset_mm": inset, "spacing_mm": spacing,
                          "inset": "centre inside the rim, perpendicular to it in base-plate x, y"}
                         if settings.edge_targets else None),
        "markers": {str(k): v.tolist() for k, v in sorted(plate.markers.items())},
        "views": views,
    }
    if settings.calib_views > 0:
        truth["calibration"] = simulate_calibration(out / "calibration", camera, rays, settings.calib_views,
                                                    settings.calib_pattern, rng, optics, settings.fmt)
    truth["render_time_s"] = round(time.perf_counter() - t0, 3)
    atomic_write_text(out / "truth.json", json.dumps(truth) + "\n")
    return truth
