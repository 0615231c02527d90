"""What a rendered frame truly shows: visible dots and markers with their exact image positions.

A point counts as seen when it projects inside the image and the rendered frame's own point map
(the world point at that pixel) lies within ``tol`` mm of it — i.e. nothing is in front of it.
A dot is listed when its centre is seen and its surface faces the camera within 85 deg
(``incidence_deg`` = angle between the surface normal and the line of sight); it is ``full`` when
its whole rim is seen too (not clipped by the object or the image edge) — its centroid is only
meaningful then.
"""

from __future__ import annotations

import numpy as np

from cellctl.photogrammetry.camera_model import CameraModel
from simulators.camera.raster import Pose
from simulators.camera.render import Rendered, SceneModel


def _seen(cam: CameraModel, pose: Pose, rendered: Rendered, pts: np.ndarray, tol: float,
          margin: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Image positions (N, 2) px of world points (N, 3) mm and whether each is seen."""
    uv = cam.project(pts, pose.rvec, pose.t)
    w, h = cam.image_size
    inside = (uv[:, 0] >= margin) & (uv[:, 1] >= margin) & (uv[:, 0] <= w - 1 - margin) & (uv[:, 1] <= h - 1 - margin)
    iu = np.clip(np.round(uv[:, 0]).astype(int), 0, w - 1)
    iv = np.clip(np.round(uv[:, 1]).astype(int), 0, h - 1)
    depth = (pts @ pose.R.T + pose.t)[:, 2]
    got = rendered.points[iv, iu].astype(np.float64)
    ok = inside & (depth > 0) & (np.linalg.norm(got - pts, axis=1) < tol)
    return uv, ok


def view_truth(scene: SceneModel, cam: CameraModel, pose: Pose, rendered: Rendered, tol: float = 1.5,
               max_incidence_deg: float = 85.0) -> dict:
    """Truth record of one frame: dots (ids into ``truth['dots']``, uv px, full flags) and markers (id -> 4x2 px)."""
    pts = scene.dot_points
    uv, ok = _seen(cam, pose, rendered, pts, tol)
    on_surface = np.array([k == "surface" for k in scene.dot_on], bool)
    nrm = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    if on_surface.any():
        nrm[on_surface] = scene.surface.normal(pts[on_surface, 0], pts[on_surface, 1])
    view = pose.centre - pts
    view /= np.linalg.norm(view, axis=1, keepdims=True)
    cos_inc = np.einsum("ij,ij->i", nrm, view)
    ok &= cos_inc > np.cos(np.radians(max_incidence_deg))
    incidence = np.degrees(np.arccos(np.clip(cos_inc, -1, 1)))
    ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    rim_r = scene.dots.radius + 2 * scene.dots.edge
    full = ok.copy()
    for a in ang:
        rim = pts.copy()
        rim[:, 0] += rim_r * np.cos(a)
        rim[:, 1] += rim_r * np.sin(a)
        if on_surface.any():
            rim[on_surface, 2] = scene.surface.f(rim[on_surface, 0], rim[on_surface, 1])
        _, rim_ok = _seen(cam, pose, rendered, rim, tol, margin=3.0)
        full &= rim_ok
    ids = np.nonzero(ok)[0]
    markers: dict[str, list] = {}
    for mid, corners in scene.plate.markers.items():
        c5 = np.concatenate([corners, corners.mean(axis=0, keepdims=True)])
        muv, mok = _seen(cam, pose, rendered, c5, tol, margin=3.0)
        if mok.all():
            markers[str(mid)] = muv[:4].round(4).tolist()
    return {
        "dots": {"ids": ids.tolist(), "uv": uv[ids].round(5).tolist(), "full": full[ids].tolist(),
                 "incidence_deg": incidence[ids].round(2).tolist()},
        "markers": markers,
        "spurious": rendered.spurious,
    }
