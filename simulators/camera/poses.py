"""Camera and network geometry of the synthetic cell: the default lens and convergent poses.

Poses are world->camera (x_cam = R x + t), world = base-plate frame (mm, z up).
"""

from __future__ import annotations

import numpy as np

from cellctl.photogrammetry.camera_model import CameraModel
from simulators.camera.raster import Pose

DEFAULT_RESOLUTION = (3072, 2048)


def default_camera(resolution: tuple[int, int] = DEFAULT_RESOLUTION) -> CameraModel:
    """The simulated camera: ~55 deg horizontal field, moderate barrel distortion and decentring."""
    w, h = DEFAULT_RESOLUTION
    K = np.array([[2890.0, 0.0, w / 2 - 0.5 + 7.3], [0.0, 2893.5, h / 2 - 0.5 - 5.1], [0.0, 0.0, 1.0]])
    cam = CameraModel(K, np.array([-0.115, 0.092, 0.00062, -0.00041, -0.021]), (w, h))
    return cam if tuple(resolution) == (w, h) else cam.scaled(tuple(resolution))  # type: ignore[arg-type]


def look_at(centre: np.ndarray, target: np.ndarray, roll: float = 0.0) -> Pose:
    """Pose of a camera at ``centre`` mm looking at ``target`` mm, image 'up' towards +z, rolled by ``roll`` rad."""
    z = target - centre
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.array([0.0, 0.0, 1.0]))
    if np.linalg.norm(x) < 1e-6:
        x = np.array([1.0, 0.0, 0.0])
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    c, s = np.cos(roll), np.sin(roll)
    R = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1.0]]) @ R
    return Pose(R, -R @ centre)


def convergent_poses(n: int, rng: np.random.Generator, distance: float = 1000.0,
                     target: tuple[float, float, float] = (0.0, 0.0, 60.0),
                     elevations_deg: tuple[float, float] = (38.0, 58.0)) -> list[Pose]:
    """``n`` cameras all around the object at about ``distance`` mm, alternating between two
    elevations, aimed at ``target`` mm with a few mm of jitter and a few degrees of roll."""
    poses = []
    tgt = np.asarray(target, float)
    for i in range(n):
        az = 2 * np.pi * i / n + rng.uniform(-0.08, 0.08)
        el = np.radians(elevations_deg[i % 2] + rng.uniform(-3, 3))
        d = distance * rng.uniform(0.95, 1.05)
        c = tgt + d * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        aim = tgt + rng.uniform(-15, 15, 3)
        poses.append(look_at(c, aim, roll=rng.uniform(-0.1, 0.1)))
    return poses


def board_poses(n: int, rng: np.random.Generator, board_extent: tuple[float, float],
                distance: tuple[float, float] = (520.0, 800.0), max_tilt_deg: float = 40.0) -> list[Pose]:
    """``n`` views of a calibration board (board frame: x right, y down, z into the board), varied in
    distance mm, tilt and where the board falls in the image, so the field corners are covered."""
    w, h = board_extent
    centre = np.array([w / 2, h / 2, 0.0])
    poses = []
    for i in range(n):
        tilt = np.radians(rng.uniform(10, max_tilt_deg) if i % 4 else rng.uniform(0, 10))
        az = rng.uniform(0, 2 * np.pi)
        d = rng.uniform(*distance)
        view_dir = np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), -np.cos(tilt)])
        c = centre + d * view_dir
        aim = centre + np.array([rng.uniform(-0.45, 0.45) * w, rng.uniform(-0.45, 0.45) * h, 0.0])
        z = aim - c
        z /= np.linalg.norm(z)
        x = np.cross(np.array([0.0, 1.0, 0.0]), z)
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        R = np.stack([x, y, z])
        roll = rng.uniform(-0.3, 0.3)
        cr, sr = np.cos(roll), np.sin(roll)
        R = np.array([[cr, sr, 0], [-sr, cr, 0], [0, 0, 1.0]]) @ R
        poses.append(Pose(R, -R @ c))
    return poses
