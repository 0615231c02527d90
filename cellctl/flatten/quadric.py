"""The best-fit quadric of measured points, as a prior shape for the B-spline surface beyond the data.

A height field over a plane has large third derivatives where the part turns steep (on a cylinder's
sides ``h''' ~ 3 y R^2 / z^5``), so a penalty on them bends the surface towards a quadratic exactly
where it is continued beyond the measured rim. A quadric (cylinder, cone, ellipsoid, paraboloid:
``p^T A p + b^T p + c = 0``) follows such a turn exactly; penalising the third derivatives of the
surface's *difference* from it lets the surface continue as the part does. Fitted with Taubin's
gradient-weighted algebraic fit (a 10 x 10 generalised eigenproblem, :func:`scipy.linalg.eig`).
Lengths mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sl

from cellctl.flatten.surface import PlaneFrame


@dataclass(frozen=True)
class Quadric:
    """``coef`` (10,): x^2, y^2, z^2, xy, xz, yz, x, y, z, 1 in the coordinates ``(p - centre) / scale``."""

    coef: np.ndarray
    centre: np.ndarray
    scale: float

    def value(self, p: np.ndarray) -> np.ndarray:
        """Algebraic value at points (n, 3) mm (0 on the quadric)."""
        return _monomials(self.normalise(p)) @ self.coef

    def normalise(self, p: np.ndarray) -> np.ndarray:
        return (np.asarray(p, dtype=float) - self.centre) / self.scale


def _monomials(q: np.ndarray) -> np.ndarray:
    x, y, z = q.T
    return np.column_stack([x * x, y * y, z * z, x * y, x * z, y * z, x, y, z, np.ones_like(x)])


def fit_quadric(points: np.ndarray) -> Quadric:
    """Taubin's fit to ``points`` (n >= 9, 3) mm: the coefficients minimising the algebraic residuals'
    sum of squares over their gradients' (a first-order distance fit)."""
    p = np.asarray(points, dtype=float)
    c = p.mean(0)
    s = float(np.sqrt(((p - c) ** 2).sum(1).mean())) or 1.0
    q = (p - c) / s
    x, y, z = q.T
    o, i = np.zeros_like(x), np.ones_like(x)
    m = _monomials(q)
    jx = np.column_stack([2 * x, o, o, y, z, o, i, o, o, o])
    jy = np.column_stack([o, 2 * y, o, x, o, z, o, i, o, o])
    jz = np.column_stack([o, o, 2 * z, o, x, y, o, o, i, o])
    w, vec = sl.eig(m.T @ m, jx.T @ jx + jy.T @ jy + jz.T @ jz)
    ok = np.isfinite(w) & (np.abs(w.imag) <= 1e-9 * np.maximum(1.0, np.abs(w.real))) & (w.real >= -1e-12)
    k = int(np.argmin(np.where(ok, w.real, np.inf)))
    return Quadric(np.real(vec[:, k]), c, s)


def quadric_heights(quad: Quadric, frame: PlaneFrame, u: np.ndarray, v: np.ndarray, near: np.ndarray,
                    max_offset: float) -> tuple[np.ndarray, np.ndarray]:
    """Heights (n,) mm above ``frame``'s plane where the normal line through (u, v) meets the
    quadric, the root nearest to ``near`` (n,) mm; and a mask of where it exists within
    ``max_offset`` mm of ``near`` (False: no root, or only far ones - beyond a cone's silhouette)."""
    base = frame.from_plane(np.column_stack([u, v, np.zeros_like(u)]))
    d = frame.axes[2]
    a0 = quad.value(base)
    ap, am = quad.value(base + d), quad.value(base - d)
    a2, a1 = (ap + am) / 2 - a0, (ap - am) / 2            # Q(base + h d) = a2 h^2 + a1 h + a0, exactly
    disc = a1 * a1 - 4 * a2 * a0
    sq = np.sqrt(np.maximum(disc, 0.0))
    lin = np.abs(a2) <= 1e-12 * (np.abs(a1) + 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = np.where(lin, -a0 / a1, (-a1 + sq) / (2 * a2))
        r2 = np.where(lin, -a0 / a1, (-a1 - sq) / (2 * a2))
    h = np.where(np.abs(r1 - near) <= np.abs(r2 - near), r1, r2)
    ok = (lin | (disc >= 0)) & np.isfinite(h) & (np.abs(h - near) <= max_offset)
    return np.where(ok, h, near), ok
