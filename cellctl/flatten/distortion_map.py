"""Distortion map: the flat mesh rendered as a PNG, each triangle coloured by its principal strain.

Per triangle the map from its 3D shape to its flat shape has singular values ``s1 >= s2`` (principal
stretches); the colour shows whichever of ``s1 - 1`` (stretch) and ``s2 - 1`` (compression) is larger
in magnitude: blue = compressed, white = exact, red = stretched; full colour at ``scale`` (a fraction,
default the largest). Rendered with Pillow; no plotting library needed.
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image, ImageDraw

from cellctl.flatten.freeboundary import local_frames


def principal_strain(vertices: np.ndarray, faces: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(F,) signed dominant principal strain of each triangle: ``s1 - 1`` or ``s2 - 1``, whichever is
    larger in magnitude (dimensionless); ``vertices`` (n, 3) mm, layout ``x`` (n, 2) mm."""
    loc, _ = local_frames(np.asarray(vertices, float), faces)
    p = np.stack([loc[:, 1] - loc[:, 0], loc[:, 2] - loc[:, 0]], 2)          # (F, 2, 2) columns = edges
    q = np.stack([x[faces[:, 1]] - x[faces[:, 0]], x[faces[:, 2]] - x[faces[:, 0]]], 2)
    s = np.linalg.svd(q @ np.linalg.inv(p), compute_uv=False)
    hi, lo = s[:, 0] - 1.0, s[:, 1] - 1.0
    return np.where(np.abs(hi) >= np.abs(lo), hi, lo)


def _colours(values: np.ndarray, scale: float) -> np.ndarray:
    t = np.clip(values / scale, -1.0, 1.0) if scale > 0 else np.zeros_like(values)
    r = np.where(t > 0, 1.0, 1.0 + t)
    b = np.where(t < 0, 1.0, 1.0 - t)
    g = 1.0 - np.abs(t)
    return (np.stack([r, g, b], 1) * 255).astype(np.uint8)


def render_png(vertices: np.ndarray, faces: np.ndarray, x: np.ndarray, size_px: int = 1000,
               scale: float | None = None) -> bytes:
    """PNG bytes of the distortion map of layout ``x`` (n, 2) mm of the mesh ``vertices`` (n, 3) mm,
    ``faces``; ``size_px`` on the long side."""
    values = principal_strain(vertices, faces, x)
    scale = float(np.abs(values).max()) if scale is None else float(scale)
    lo, hi = x.min(0), x.max(0)
    ext = max(float((hi - lo).max()), 1e-9)
    margin = 20
    px = (x - lo) / ext * (size_px - 2 * margin) + margin
    w = int((hi[0] - lo[0]) / ext * (size_px - 2 * margin)) + 2 * margin
    h = int((hi[1] - lo[1]) / ext * (size_px - 2 * margin)) + 2 * margin + 30
    img = Image.new("RGB", (max(w, 200), h), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    cols = _colours(values, scale)
    for tri, c in zip(faces, cols):
        pts = [(float(px[i, 0]), float(h - 30 - px[i, 1])) for i in tri]
        draw.polygon(pts, fill=tuple(int(v) for v in c))
    draw.text((margin, h - 25), f"principal strain: blue -{scale * 100:.3f} %  white 0  red +{scale * 100:.3f} %",
              fill=(0, 0, 0))
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()
