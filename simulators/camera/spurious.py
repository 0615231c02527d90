"""Spurious blobs: bright things in a frame that are not projected dots.

Kinds: ``speck`` (round and dot-sized: only geometry across views can reject it), ``streak``
(elongated), ``ring``, ``large`` (several times a dot) and ``faint`` (low contrast).  Drawn
additively (grey levels) with 4x4 supersampling, at random image positions near the dots.
"""

from __future__ import annotations

import numpy as np

KINDS = ("speck", "speck", "streak", "ring", "large", "faint")


def _profile(kind: str, xx: np.ndarray, yy: np.ndarray, r: float, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    a = xx * c + yy * s
    b = -xx * s + yy * c
    if kind == "streak":
        return ((a / (5.0 * r)) ** 2 + (b / (0.45 * r)) ** 2 <= 1).astype(np.float32)
    if kind == "ring":
        rho = np.hypot(a, b)
        return (np.abs(rho - 1.4 * r) <= 0.35 * r).astype(np.float32)
    if kind == "large":
        return (np.hypot(a, b) <= 4.5 * r).astype(np.float32)
    return ((a / r) ** 2 + (b / (0.8 * r)) ** 2 <= 1).astype(np.float32)


def draw_spurious(img: np.ndarray, count: int, rng: np.random.Generator, avoid_uv: np.ndarray | None,
                  dot_radius_px: float) -> list[dict]:
    """Add ``count`` blobs to ``img`` (float32 grey levels, in place) near but not on ``avoid_uv`` px.

    Returns one record per blob: ``{"uv": [u, v], "kind": str}``.
    """
    h, w = img.shape
    if avoid_uv is not None and len(avoid_uv):
        lo = np.maximum(avoid_uv.min(axis=0) - 6 * dot_radius_px, 0)
        hi = np.minimum(avoid_uv.max(axis=0) + 6 * dot_radius_px, [w - 1, h - 1])
    else:
        lo, hi = np.array([0.0, 0.0]), np.array([w - 1.0, h - 1.0])
    out: list[dict] = []
    tries = 0
    while len(out) < count and tries < 50 * max(count, 1):
        tries += 1
        kind = KINDS[len(out) % len(KINDS)]
        r = dot_radius_px * rng.uniform(0.7, 1.3)
        ext = r * (5.5 if kind in ("large", "streak") else 2.5) + 3
        u, v = rng.uniform(lo, hi)
        if u - ext < 0 or v - ext < 0 or u + ext >= w or v + ext >= h:
            continue
        if avoid_uv is not None and len(avoid_uv) and np.hypot(*(avoid_uv - (u, v)).T).min() < 3 * dot_radius_px + ext:
            continue
        if any(np.hypot(o["uv"][0] - u, o["uv"][1] - v) < 2 * ext for o in out):
            continue
        x0, x1, y0, y1 = int(u - ext), int(u + ext) + 1, int(v - ext), int(v + ext) + 1
        ss = 4
        yy, xx = np.mgrid[y0:y1:1 / ss, x0:x1:1 / ss].astype(np.float32)
        prof = _profile(kind, xx + (0.5 / ss - 0.5) - u, yy + (0.5 / ss - 0.5) - v, r, rng.uniform(0, np.pi))
        prof = prof.reshape(y1 - y0, ss, x1 - x0, ss).mean(axis=(1, 3))
        amp = rng.uniform(8, 12) if kind == "faint" else rng.uniform(40, 70)
        img[y0:y1, x0:x1] += amp * prof
        out.append({"uv": [float(u), float(v)], "kind": kind})
    return out
