"""Sub-pixel refinement of a coded target's outer corners from its four edges.

OpenCV's corner refinement works on saddle (X) corners; a marker's outer corner is an L corner
(black square on white paper), where it is biased by a few tenths of a pixel.  Here each of the
four outer edges is located to sub-pixel precision along many normals (centroid of the intensity
derivative across the edge), a quadratic curve is fitted to each edge (lens distortion bends
straight edges slightly), and each corner is the intersection of its two edge curves.  Image
coordinates px.

When the camera is known, the edge points are first undistorted (into the pinhole image of the
same K), where a marker's edges are exactly straight: a line is fitted to each and the corners
are mapped back through the lens.  Without it, a line fitted to a short edge that the lens
bends (a quadratic is not measurable there) is displaced towards the bow's outside; for barrel
distortion that moves every marker's corners — and its centre — outwards, in proportion to the
distance from the image centre (a few hundredths of a pixel at 1536x1024: an apparent
magnification of the plate that biases the camera poses by ~0.03 mm).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from cellctl.photogrammetry.camera_model import CameraModel

#: edges longer than this (px) are fitted with a quadratic, shorter ones with a line
QUADRATIC_EDGE_PX = 150.0


def _edge_profiles(img: np.ndarray, a: np.ndarray, b: np.ndarray, outward: np.ndarray, half: float,
                   samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Intensity profiles (K, M) across the edge a->b: base points (K, 2) px, offsets (M,) px along ``outward``."""
    t = np.linspace(0.12, 0.88, samples)
    offs = np.arange(-half, half + 1e-9, 0.25)
    base = a[None, :] + (b - a)[None, :] * t[:, None]
    pts = base[:, None, :] + offs[None, :, None] * outward[None, None, :]
    prof = cv2.remap(img, pts[..., 0].astype(np.float32), pts[..., 1].astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE).astype(np.float64)
    return base, offs, prof


def _edge_points(base: np.ndarray, offs: np.ndarray, prof: np.ndarray, outward: np.ndarray,
                 ink: float, paper: float) -> np.ndarray:
    """Sub-pixel points (K', 2) px of a dark-to-bright edge from its profiles.

    A profile is used only when its inner end is black ink and its outer end white paper (levels
    ``ink``, ``paper`` from the whole marker): where something else — the object, the paper's
    edge — lies within the window, the edge position would be biased."""
    contrast = paper - ink
    inner, outer = prof[:, :2].mean(axis=1), prof[:, -3:].mean(axis=1)
    good = (np.abs(outer - paper) < 0.15 * contrast) & (np.abs(inner - ink) < 0.15 * contrast)
    good &= prof.max(axis=1) < paper + 0.15 * contrast
    deriv = np.gradient(prof, axis=1)
    peak = deriv.max(axis=1)
    good &= peak > 0.3 * np.median(peak)
    w = np.clip(deriv - 0.25 * peak[:, None], 0, None)
    tot = w.sum(axis=1)
    good &= tot > 0
    off = (w * offs[None, :]).sum(axis=1) / np.where(tot > 0, tot, 1)
    return (base + off[:, None] * outward[None, :])[good]


def _fit_edge(points: np.ndarray, a: np.ndarray, tangent: np.ndarray, normal: np.ndarray, quadratic: bool):
    """Line or quadratic e(s) = c0 + c1 s (+ c2 s^2) of the normal offset e against arc position s (from a).

    The quadratic term (lens distortion bending a long edge) is only fitted when ``quadratic``: on a
    short edge it is not measurable and its extrapolation to the corners would add error."""
    s = (points - a) @ tangent
    e = (points - a) @ normal
    keep = np.ones(len(s), bool)
    coef = np.zeros(3)
    for _ in range(2):
        if keep.sum() < 5:
            return None
        coef = np.polyfit(s[keep], e[keep], 2 if quadratic and keep.sum() >= 8 else 1)
        if len(coef) == 2:
            coef = np.r_[0.0, coef]
        res = e - np.polyval(coef, s)
        mad = 1.4826 * np.median(np.abs(res[keep])) + 0.02
        keep = np.abs(res) < 3.5 * mad
    return coef


def _pinhole(uv: np.ndarray, camera: "CameraModel") -> np.ndarray:
    """Undistorted pixel positions (N, 2): the pinhole image (same K) of image points ``uv`` px."""
    xn = camera.undistort(uv)
    return np.column_stack([camera.fx * xn[:, 0] + camera.cx, camera.fy * xn[:, 1] + camera.cy])


def _lens(uv: np.ndarray, camera: "CameraModel") -> np.ndarray:
    """Image positions (N, 2) px of pinhole-image points ``uv`` (inverse of :func:`_pinhole`)."""
    xn = np.column_stack([(uv[:, 0] - camera.cx) / camera.fx, (uv[:, 1] - camera.cy) / camera.fy, np.ones(len(uv))])
    out, _ = cv2.projectPoints(xn, np.zeros(3), np.zeros(3), camera.K, camera.dist)
    return out.reshape(-1, 2)


def refine_quad(gray: np.ndarray, quad: np.ndarray, bits: int = 6,
                camera: "CameraModel | None" = None) -> np.ndarray | None:
    """Refined corners (4, 2) px of a marker ``quad`` (ArUco order) whose outer edges are dark-inside,
    bright-outside; ``bits`` across the marker including its border (4x4 dictionary: 6); with
    ``camera``, edges are fitted as straight lines in the undistorted image.

    Returns None when an edge cannot be measured (too short, too little contrast, or covered over
    more than two thirds of its length): such a marker's corners are not trustworthy."""
    img = gray if gray.dtype == np.float32 else gray.astype(np.float32)
    q = np.asarray(quad, dtype=np.float64).reshape(4, 2)
    centre = q.mean(axis=0)
    frames, profiles = [], []
    for k in range(4):
        a, b = q[k], q[(k + 1) % 4]
        length = float(np.linalg.norm(b - a))
        if length < 12:
            return None
        tangent = (b - a) / length
        normal = np.array([-tangent[1], tangent[0]])
        if normal @ ((a + b) / 2 - centre) < 0:
            normal = -normal
        half = float(np.clip(0.35 * length / bits, 1.0, 4.0))
        frames.append((a, tangent, normal, length))
        profiles.append(_edge_profiles(img, a, b, normal, half, int(np.clip(length / 2, 10, 80))))
    ink = float(np.median(np.concatenate([p[:, :2].ravel() for _, _, p in profiles])))
    paper = float(np.median(np.concatenate([p[:, -3:].ravel() for _, _, p in profiles])))
    if paper - ink < 20:
        return None
    qf = q if camera is None else _pinhole(q, camera)
    edges = []
    for k, ((a, tangent, normal, length), (base, offs, prof)) in enumerate(zip(frames, profiles)):
        pts = _edge_points(base, offs, prof, normal, ink, paper)
        quadratic = length > QUADRATIC_EDGE_PX
        if camera is not None:   # the same edge, straight, in the pinhole image
            pts = _pinhole(pts, camera) if len(pts) else pts
            a, b = qf[k], qf[(k + 1) % 4]
            tangent = (b - a) / np.linalg.norm(b - a)
            normal = np.array([-tangent[1], tangent[0]])
            if normal @ ((a + b) / 2 - qf.mean(axis=0)) < 0:
                normal = -normal
            quadratic = False
        coef = _fit_edge(pts, a, tangent, normal, quadratic) if len(pts) >= max(5, len(base) // 3) else None
        if coef is None:
            return None
        edges.append((a, tangent, normal, coef))
    out = np.empty((4, 2))
    for k in range(4):
        ea, eb = edges[(k - 1) % 4], edges[k]   # the edge ending at corner k, the edge starting there
        p = qf[k].copy()
        for _ in range(6):
            lines = []
            for a, t, n, c in (ea, eb):
                s = float((p - a) @ t)
                e = (c[0] * s + c[1]) * s + c[2]        # the edge curve and its slope (Horner, as np.polyval)
                de = 2.0 * c[0] * s + c[1]
                lines.append((a + s * t + e * n, t + de * n))
            (p1, d1), (p2, d2) = lines
            det = d2[0] * d1[1] - d1[0] * d2[1]         # of [d1, -d2]: p1 + u d1 = p2 + v d2 (Cramer)
            if abs(det) < 1e-9:
                return None
            r = p2 - p1
            p = p1 + ((d2[0] * r[1] - r[0] * d2[1]) / det) * d1
        out[k] = p
    if camera is not None:
        out = _lens(out, camera)
    if np.abs(out - q).max() > 3.0:
        return None
    return out
