"""Shared helpers of the recon tests: small synthetic bundle-adjustment scenes with known truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """(rvec, tvec) of an OpenCV camera at ``eye`` (mm) looking at ``target`` (world -> camera)."""
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    r = np.stack([x, y, z])
    rvec, _ = cv2.Rodrigues(r)
    return rvec.ravel(), -r @ eye


class Scene:
    """A ring of convergent cameras about 1 m from a patch of points (mm), with a Brown camera."""

    def __init__(self, n_cams: int = 8, n_points: int = 60, seed: int = 0, noise_px: float = 0.2,
                 spread: float = 150.0) -> None:
        rng = np.random.default_rng(seed)
        self.K = np.array([[2400.0, 0, 1536.0], [0, 2400.0, 1024.0], [0, 0, 1]])
        self.dist = np.array([-0.08, 0.03, 0.0005, -0.0003, 0.0])
        self.size = (3072, 2048)
        xy = rng.uniform(-spread, spread, (n_points, 2))
        z = 0.002 * (xy[:, 0] ** 2 - xy[:, 1] ** 2) + rng.uniform(0, 20, n_points)
        self.points = np.column_stack([xy, z])
        self.rvecs, self.tvecs = [], []
        for i in range(n_cams):
            a = 2 * np.pi * i / n_cams
            eye = np.array([700 * np.cos(a), 700 * np.sin(a), 700.0]) + rng.normal(0, 20, 3)
            rv, tv = look_at(eye, np.array([0.0, 0.0, 0.0]) + rng.normal(0, 5, 3))
            self.rvecs.append(rv)
            self.tvecs.append(tv)
        self.rvecs, self.tvecs = np.array(self.rvecs), np.array(self.tvecs)
        cams, pts, uv = [], [], []
        for c in range(n_cams):
            img, _ = cv2.projectPoints(self.points, self.rvecs[c], self.tvecs[c], self.K, self.dist)
            img = img.reshape(-1, 2) + rng.normal(0, noise_px, (n_points, 2))
            cams += [c] * n_points
            pts += list(range(n_points))
            uv.append(img)
        self.obs_cam = np.array(cams)
        self.obs_pt = np.array(pts)
        self.uv = np.vstack(uv)
        self.rng = rng

    @property
    def intrinsics(self) -> np.ndarray:
        k = self.K
        d = self.dist
        return np.array([k[0, 0], k[1, 1], k[0, 2], k[1, 2], d[0], d[1], d[2], d[3], d[4]])

    @property
    def cams(self) -> np.ndarray:
        return np.hstack([self.rvecs, self.tvecs])


@pytest.fixture
def scene() -> Scene:
    return Scene()


@pytest.fixture
def make_scene():
    """The :class:`Scene` constructor, for tests that want other seeds or noise."""
    return Scene


class Cell:
    """Synthetic detections of the cell without rendering: the default plate's coded targets and a
    saddle of dots (50 mm grid), seen by ``n_views`` convergent cameras at ~1 m (cv2.projectPoints
    plus Gaussian noise). ``spurious`` adds that fraction of random blobs to every view;
    ``drop`` removes that fraction of the dot detections at random (dots seen in few views)."""

    def __init__(self, n_views: int = 10, seed: int = 0, noise_px: float = 0.03, spurious: float = 0.0,
                 drop: float = 0.0, line: bool = False) -> None:
        from cellctl.photogrammetry.camera_model import CameraModel
        from cellctl.photogrammetry.plate import default_plate
        from cellctl.photogrammetry.reconstruct import ViewDetections

        rng = np.random.default_rng(seed)
        self.plate = default_plate()
        self.camera = CameraModel(np.array([[1445.0, 0, 771.0], [0, 1446.7, 509.0], [0, 0, 1]]),
                                  np.array([-0.115, 0.092, 0.00062, -0.00041, -0.021]), (1536, 1024))
        g = np.arange(-125.0, 126.0, 50.0)
        xx, yy = np.meshgrid(g, g)
        xy = np.column_stack([xx.ravel(), yy.ravel()])
        self.dots = np.column_stack([xy, 90.0 + 40.0 * ((xy[:, 0] / 150) ** 2 - (xy[:, 1] / 150) ** 2)])
        self.poses = []
        self.detections = []
        target = np.array([0.0, 0.0, 60.0])
        for i in range(n_views):
            if line:
                eye = np.array([-600.0 + 1200.0 * i / max(n_views - 1, 1), -700.0, 750.0])
            else:
                az = 2 * np.pi * i / n_views + rng.uniform(-0.08, 0.08)
                el = np.radians((38.0, 58.0)[i % 2])
                eye = target + 1000.0 * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
            rvec, tvec = look_at(eye, target + rng.uniform(-10, 10, 3))
            self.poses.append((rvec, tvec))
            w, h = self.camera.image_size
            markers = {}
            for mid, corners in self.plate.markers.items():
                uv = self.camera.project(corners, rvec, tvec)
                if np.all((uv > 5) & (uv < [w - 5, h - 5])):
                    markers[mid] = uv + rng.normal(0, noise_px * 2, uv.shape)
            uv = self.camera.project(self.dots, rvec, tvec)
            ok = np.all((uv > 5) & (uv < [w - 5, h - 5]), axis=1) & (rng.uniform(size=len(uv)) >= drop)
            dots = uv[ok] + rng.normal(0, noise_px, (int(ok.sum()), 2))
            n_sp = int(round(spurious * len(dots)))
            if n_sp:
                lo, hi = dots.min(axis=0) - 50, dots.max(axis=0) + 50
                dots = np.vstack([dots, rng.uniform(lo, hi, (n_sp, 2))])
            dots = dots[rng.permutation(len(dots))]
            self.detections.append(ViewDetections(f"view_{i:03d}.png", markers, dots))


@pytest.fixture
def make_cell():
    """The :class:`Cell` constructor."""
    return Cell
