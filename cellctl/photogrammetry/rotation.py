"""Angle-axis (Rodrigues) rotations of many points at once, with the exact derivative.

A rotation is a 3-vector ``w`` (rad): axis ``w/|w|``, angle ``|w|``. The derivative of
``R(w) X`` with respect to ``w`` is the closed form of Gallego & Yezzi (2015),
``-R [X]x (w w^T + (R^T - I) [w]x) / |w|^2``, with its limit ``-[X]x`` near ``w = 0``.
"""

from __future__ import annotations

import numpy as np

_SMALL = 1e-12  # rad^2 below which the first-order forms are used


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices ``[v]x`` of shape (..., 3, 3) for vectors (..., 3)."""
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )


def rotation_matrices(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of angle-axis vectors ``w`` (N, 3), rad."""
    w = np.asarray(w, dtype=float).reshape(-1, 3)
    theta2 = np.einsum("ij,ij->i", w, w)
    theta = np.sqrt(theta2)
    small = theta2 < _SMALL
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    k = skew(w)
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + a[:, None, None] * k + b[:, None, None] * (k @ k)


def rotate_points(w: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Rotate points ``x`` (N, 3) by angle-axis ``w`` (N, 3) rad, one rotation per point.

    Uses the Rodrigues formula directly (no matrices): ``x cos t + (k x x) sin t + k (k.x)(1 - cos t)``.
    """
    theta2 = np.einsum("ij,ij->i", w, w)
    small = theta2 < _SMALL
    theta = np.sqrt(np.where(small, 1.0, theta2))
    cross = np.cross(w, x)
    out = np.empty_like(x)
    if np.any(~small):
        big = ~small
        t = theta[big]
        c, s = np.cos(t), np.sin(t)
        kdotx = np.einsum("ij,ij->i", w[big], x[big]) / (t * t)
        out[big] = (
            x[big] * c[:, None] + cross[big] * (s / t)[:, None] + w[big] * (kdotx * (1.0 - c))[:, None]
        )
    if np.any(small):
        out[small] = x[small] + cross[small]
    return out


def rotate_points_jacobian(w: np.ndarray, r: np.ndarray, x: np.ndarray) -> np.ndarray:
    """d(R(w) x)/dw, shape (N, 3, 3), for angle-axis ``w`` (N, 3), matrices ``r`` (N, 3, 3), points ``x``.

    ``r`` must be ``rotation_matrices(w)`` (passed in because callers already have it).
    """
    theta2 = np.einsum("ij,ij->i", w, w)
    small = theta2 < _SMALL
    rx = r @ skew(x)  # R [x]x
    out = np.empty((len(w), 3, 3))
    if np.any(~small):
        big = ~small
        wb = w[big]
        inner = wb[:, :, None] * wb[:, None, :] + (np.swapaxes(r[big], 1, 2) - np.eye(3)) @ skew(wb)
        out[big] = -(rx[big] @ inner) / theta2[big][:, None, None]
    if np.any(small):
        out[small] = -skew(x[small])
    return out


def rotation_jacobian_factors(w: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Per-rotation matrices ``C`` (N, 3, 3) with ``d(R(w) x)/dw = -[R x]x C`` for every point x.

    From the closed form above, since ``R [x]x = [R x]x R``:
    ``C = R (w w^T + (R^T - I)[w]x) / |w|^2``, and ``C = I`` at ``w = 0``. Lets a bundle
    adjustment pay for the angle-axis derivative once a camera instead of once an observation.
    """
    theta2 = np.einsum("ij,ij->i", w, w)
    small = theta2 < _SMALL
    out = np.broadcast_to(np.eye(3), (len(w), 3, 3)).copy()
    if np.any(~small):
        big = ~small
        wb = w[big]
        inner = wb[:, :, None] * wb[:, None, :] + (np.swapaxes(r[big], 1, 2) - np.eye(3)) @ skew(wb)
        out[big] = (r[big] @ inner) / theta2[big][:, None, None]
    return out
