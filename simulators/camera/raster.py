"""Ray geometry for the synthetic camera: per-pixel rays through a Brown lens, planes, meshes.

A :class:`RayMap` holds, for every pixel centre of the distorted image, the undistorted
normalised ray (x/z, y/z) — computed once per camera with OpenCV's iterative undistortion — so
that planes are rendered by intersecting rays and sampling a texture with ``cv2.remap``, which
applies the lens distortion exactly.  Meshes are rasterised into a triangle-id buffer in
painter's order (far to near) with ``cv2.fillConvexPoly``; each covered pixel's ray is then
intersected with its triangle, and (for height fields) refined by Newton steps onto the analytic
surface.  Lengths mm, image coordinates px.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cellctl.photogrammetry.camera_model import CameraModel


@dataclass
class RayMap:
    """Undistorted normalised coordinates (h, w) float32 of every pixel centre of ``camera``."""

    camera: CameraModel
    xn: np.ndarray
    yn: np.ndarray
    _r2: np.ndarray | None = None

    def radius2(self) -> np.ndarray:
        """Squared distance (h, w) float32 of every pixel from the principal point, 1 at the image corner."""
        if self._r2 is None:
            w, h = self.camera.image_size
            xx = (np.arange(w, dtype=np.float32) - np.float32(self.camera.cx)) ** 2
            yy = (np.arange(h, dtype=np.float32) - np.float32(self.camera.cy)) ** 2
            self._r2 = (yy[:, None] + xx[None, :]) / np.float32((w / 2) ** 2 + (h / 2) ** 2)
        return self._r2

    @classmethod
    def build(cls, camera: CameraModel) -> "RayMap":
        w, h = camera.image_size
        u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12)
        und = cv2.undistortPoints(pts, camera.K, camera.dist, None, None, None, crit).reshape(h, w, 2)
        return cls(camera, np.ascontiguousarray(und[..., 0], np.float32), np.ascontiguousarray(und[..., 1], np.float32))


@dataclass
class Pose:
    """World->camera pose: x_cam = R x_world + t (R (3, 3), t (3,) mm)."""

    R: np.ndarray
    t: np.ndarray

    @property
    def centre(self) -> np.ndarray:
        """Camera centre in the world frame, mm."""
        return -self.R.T @ self.t

    @property
    def rvec(self) -> np.ndarray:
        return cv2.Rodrigues(self.R)[0].ravel()


def world_rays(rays: RayMap, pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World-frame ray directions (dx, dy, dz) (h, w) float32 (not normalised; camera z component 1)."""
    r = pose.R.astype(np.float32)
    dx = r[0, 0] * rays.xn + r[1, 0] * rays.yn + r[2, 0]
    dy = r[0, 1] * rays.xn + r[1, 1] * rays.yn + r[2, 1]
    dz = r[0, 2] * rays.xn + r[1, 2] * rays.yn + r[2, 2]
    return dx, dy, dz


def plane_hits(centre: np.ndarray, d: tuple[np.ndarray, np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Intersections (X, Y, s) of the rays with the plane z = 0; s <= 0 where the ray misses it."""
    dx, dy, dz = d
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.float32(-centre[2]) / dz
    s = np.where(np.isfinite(s), s, -1).astype(np.float32)
    return np.float32(centre[0]) + s * dx, np.float32(centre[1]) + s * dy, s


def rasterise_ids(camera: CameraModel, pose: Pose, verts: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Triangle-id buffer (h, w) int32 (-1 = empty) of the mesh, nearest triangle wins (painter's order)."""
    w, h = camera.image_size
    cam = verts @ pose.R.T + pose.t
    uv = camera.project(verts, pose.rvec, pose.t)
    ids = np.full((h, w), -1, np.int32)
    depth = cam[tris, 2].mean(axis=1)
    order = np.argsort(-depth)
    shift = 4
    pts = np.round(uv * (1 << shift)).astype(np.int32)
    tri_pts = pts[tris]
    lim = np.array([w, h]) * (1 << shift)
    for i in order:
        p = tri_pts[i]
        if (p < -lim).any() or (p > 2 * lim).any() or cam[tris[i], 2].min() <= 1.0:
            continue
        cv2.fillConvexPoly(ids, p, int(i), lineType=cv2.LINE_8, shift=shift)
    return ids


def triangle_planes(verts: np.ndarray, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (T, 3) and offsets (T,) (n . x = d) of the triangles."""
    p0, p1, p2 = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
    n = np.cross(p1 - p0, p2 - p0)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return n, np.einsum("ij,ij->i", n, p0)
