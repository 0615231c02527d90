"""Fold-free free-boundary layout: symmetric Dirichlet energy minimised by SLIM (Rabinovich et al. 2017).

Per triangle ``t`` with 3D area ``A_t`` and Jacobian ``J_t`` (2x2, from the triangle's own plane to the
layout) the symmetric Dirichlet energy is ``A_t (|J|^2 + |J^-1|^2) = A_t sum_i (s_i^2 + s_i^-2)``
(``s_i`` the singular values): infinite for a collapsed triangle, so a minimiser that never crosses a
fold stays locally injective. Each SLIM iteration: local step - per triangle the closest rotation
``R = U V^T`` and the weight ``W = U diag(w) U^T`` with ``w_i^2 = (s_i + 1)(s_i^2 + 1) / s_i^3`` (the
reweighting that makes the proxy's gradient the energy's); global step - the sparse least squares
``sum_t A_t |W_t (J_t(x) - R_t)|^2`` (normal equations, sparse LU); then a line search along the step,
first cut to 90 % of the largest fold-free length (the first root of any triangle's signed-area
quadratic), halved until the energy drops. Lengths mm.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from cellctl.errors import GeometryError
from cellctl.flatten.energy import signed_areas
from cellctl.flatten.solve import LaggedSolver, max_fold_free_step


def gradient_operators(loc: np.ndarray, area: np.ndarray) -> np.ndarray:
    """(F, 3, 2) gradients of the three corner hat functions in each triangle's own plane (1/mm)."""
    grads = np.empty((len(area), 3, 2))
    for j in range(3):
        e = loc[:, (j + 2) % 3] - loc[:, (j + 1) % 3]
        grads[:, j] = np.stack([-e[:, 1], e[:, 0]], 1) / (2 * area)[:, None]
    return grads


def jacobians(x: np.ndarray, faces: np.ndarray, grads: np.ndarray) -> np.ndarray:
    """(F, 2, 2) Jacobians ``J[t, k, j] = d x_k / d local_j`` of the layout ``x`` (n, 2) mm."""
    return np.einsum("tck,tcj->tkj", x[faces], grads)


def symmetric_dirichlet(jac: np.ndarray, area: np.ndarray) -> float:
    """``sum_t A_t (|J|^2 + |J^-1|^2)`` (mm^2); inf if any triangle is collapsed or folded."""
    det = jac[:, 0, 0] * jac[:, 1, 1] - jac[:, 0, 1] * jac[:, 1, 0]
    if np.any(det <= 0):
        return np.inf
    fro = np.einsum("tkj,tkj->t", jac, jac)
    return float(np.dot(area, fro * (1.0 + 1.0 / (det * det))))


class Slim:
    """SLIM iterations on one mesh: build once (triangle frames, gradient operators), then
    :meth:`run` from a fold-free layout."""

    def __init__(self, loc: np.ndarray, area: np.ndarray, faces: np.ndarray, n_vertices: int) -> None:
        self.faces = np.asarray(faces, dtype=np.int64)
        self.area = area
        self.grads = gradient_operators(loc, area)
        self.n = n_vertices
        nf = len(self.faces)
        t = np.arange(nf)
        # rows 4t + 2i + j, columns 2 * vertex + k: entry sqrt(A) W[i, k] grad[c, j]
        i, j, c, k = np.meshgrid(np.arange(2), np.arange(2), np.arange(3), np.arange(2), indexing="ij")
        self._i, self._j, self._c, self._k = (a.ravel() for a in (i, j, c, k))
        self.rows = (4 * t[:, None] + 2 * self._i + self._j).ravel()
        self.cols = (2 * self.faces[:, self._c] + self._k).ravel()
        self.sqrt_area = np.sqrt(area)
        self.linear = LaggedSolver(max_cg=0)      # the weights change too much for a lagged LU

    def energy(self, x: np.ndarray) -> float:
        return symmetric_dirichlet(jacobians(x, self.faces, self.grads), self.area)

    def _step(self, x: np.ndarray) -> np.ndarray:
        jac = jacobians(x, self.faces, self.grads)
        # closed-form 2x2 SVD: J = Rot(phi) diag(s1, s2) Rot(theta)
        a, b, c, d = jac[:, 0, 0], jac[:, 0, 1], jac[:, 1, 0], jac[:, 1, 1]
        e, f, g, h = (a + d) / 2, (a - d) / 2, (c + b) / 2, (c - b) / 2
        q, r = np.hypot(e, h), np.hypot(f, g)
        s = np.maximum(np.stack([q + r, q - r], 1), 1e-12)
        a1, a2 = np.arctan2(g, f), np.arctan2(h, e)
        phi = (a2 + a1) / 2
        w = np.sqrt((s + 1.0) * (s * s + 1.0) / s ** 3)                    # (F, 2)
        cp, sp_ = np.cos(phi), np.sin(phi)
        wmat = np.empty((len(a), 2, 2))                                     # U diag(w) U^T, U = Rot(phi)
        wmat[:, 0, 0] = w[:, 0] * cp * cp + w[:, 1] * sp_ * sp_
        wmat[:, 1, 1] = w[:, 0] * sp_ * sp_ + w[:, 1] * cp * cp
        wmat[:, 0, 1] = wmat[:, 1, 0] = (w[:, 0] - w[:, 1]) * cp * sp_
        cr, sr = np.cos(a2), np.sin(a2)                                     # R = U V^T = Rot(a2)
        rot = np.stack([np.stack([cr, -sr], 1), np.stack([sr, cr], 1)], 1)
        vals = (self.sqrt_area[:, None] * wmat[:, self._i, self._k]
                * self.grads[:, self._c, self._j]).ravel()
        a = sp.csr_matrix((vals, (self.rows, self.cols)), shape=(4 * len(self.faces), 2 * self.n))
        b = (self.sqrt_area[:, None, None] * (wmat @ rot)).reshape(-1)
        at = a.T.tocsr()
        lhs = (at @ a).tocsc()
        reg = 1e-10 * float(lhs.diagonal().mean())                        # fixes the free translation
        rhs = at @ b + reg * x.ravel()
        return self.linear.solve((lhs + reg * sp.identity(2 * self.n, format="csc")).tocsc(),
                                 rhs).reshape(-1, 2) - x

    def run(self, x0: np.ndarray, iterations: int = 10, rtol: float = 1e-3) -> tuple[np.ndarray, list[float]]:
        """Iterate from the fold-free layout ``x0`` (n, 2) mm; stop after ``iterations`` or when a
        step lowers the energy by less than ``rtol`` (relative). Returns the layout and the energies."""
        x = np.array(x0, dtype=float)
        e = self.energy(x)
        if not np.isfinite(e):
            raise GeometryError("SLIM: the start layout has folded or collapsed triangles")
        history = [e]
        for _ in range(iterations):
            d = self._step(x)
            alpha = min(1.0, 0.9 * max_fold_free_step(self.faces, x, d))
            for _ in range(20):
                xn = x + alpha * d
                en = self.energy(xn)
                if en < e and np.all(signed_areas(xn, self.faces) > 0):
                    break
                alpha *= 0.5
            else:
                break
            decrease = (e - en) / e
            x, e = xn, en
            history.append(e)
            if decrease < rtol:
                break
        return x, history
