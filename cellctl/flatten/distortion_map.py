"""Distortion map: the flat mesh rendered as a PNG, each triangle coloured by its mean edge strain.

Blue = compressed, white = exact, red = stretched; full colour at ``scale`` (a fraction, default the
largest |strain|). Rendered with Pillow; no plotting library needed.
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image, ImageDraw

from cellctl.flatten.energy import Energy


def triangle_strain(energy: Energy, x: np.ndarray) -> np.ndarray:
    """Signed mean relative edge-length change (F,) of each triangle (dimensionless)."""
    strain = energy.distance_strain(x)
    lookup = {(int(a), int(b)): k for k, (a, b) in enumerate(energy.edges)}
    f = energy.faces
    idx = np.array([[lookup[tuple(sorted((int(t[i]), int(t[(i + 1) % 3]))))] for i in range(3)] for t in f])
    return strain[idx].mean(1)


def _colours(values: np.ndarray, scale: float) -> np.ndarray:
    t = np.clip(values / scale, -1.0, 1.0) if scale > 0 else np.zeros_like(values)
    r = np.where(t > 0, 1.0, 1.0 + t)
    b = np.where(t < 0, 1.0, 1.0 - t)
    g = 1.0 - np.abs(t)
    return (np.stack([r, g, b], 1) * 255).astype(np.uint8)


def render_png(energy: Energy, x: np.ndarray, size_px: int = 1000, scale: float | None = None) -> bytes:
    """PNG bytes of the distortion map of layout ``x`` (n, 2) mm, ``size_px`` on the long side."""
    values = triangle_strain(energy, x)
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
    for tri, c in zip(energy.faces, cols):
        pts = [(float(px[i, 0]), float(h - 30 - px[i, 1])) for i in tri]
        draw.polygon(pts, fill=tuple(int(v) for v in c))
    draw.text((margin, h - 25), f"edge strain: blue -{scale * 100:.3f} %  white 0  red +{scale * 100:.3f} %",
              fill=(0, 0, 0))
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()
