"""Robust losses of the bundle adjustment, as functions of the squared residual norm ``s`` (px^2).

``rho(s)`` replaces ``s`` in the cost ``1/2 sum rho(s)``; ``rho'(s)`` is the weight of the
iteratively re-weighted least squares step. ``a`` is the scale in px where the loss departs
from the quadratic (Ceres' convention: Huber ``rho = 2 a sqrt(s) - a^2`` beyond ``s = a^2``;
Cauchy ``rho = a^2 log(1 + s / a^2)``).
"""

from __future__ import annotations

import numpy as np

LOSSES = ("none", "huber", "cauchy")


def loss_terms(s: np.ndarray, loss: str, a: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """``(rho(s), rho'(s))`` for squared residual norms ``s`` (px^2) and scale ``a`` px."""
    if loss == "none":
        return s, np.ones_like(s)
    a2 = a * a
    if loss == "huber":
        root = np.sqrt(s)
        inside = s <= a2
        rho = np.where(inside, s, 2.0 * a * root - a2)
        w = np.where(inside, 1.0, a / np.maximum(root, 1e-300))
        return rho, w
    if loss == "cauchy":
        return a2 * np.log1p(s / a2), 1.0 / (1.0 + s / a2)
    raise ValueError(f"unknown loss {loss!r}; expected one of {', '.join(LOSSES)}")
