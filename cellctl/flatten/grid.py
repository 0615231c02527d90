"""Isoparametric grids: surface nodes where u- and v-curves cross, and their triangulation.

A grid holds ``nodes[i, j]`` (mm), ``i`` along the u-curves (rows of constant ``j``) and ``j``
along the v-curves. Each grid quad ``(i, j) (i+1, j) (i+1, j+1) (i, j+1)`` is split into two
triangles, so the triangle sides joining nodes on one curve approximate that curve (the
paper's "strips of triangles between two isoparametric curves").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cellctl.errors import GeometryError


@dataclass(frozen=True)
class IsoGrid:
    """Nodes of an ``n_u x n_v`` isoparametric grid, mm, shape (n_u, n_v, 3)."""

    nodes: np.ndarray

    def __post_init__(self) -> None:
        p = np.asarray(self.nodes, dtype=float)
        if p.ndim != 3 or p.shape[2] != 3:
            raise GeometryError(f"isoparametric grid: expected nodes of shape (n_u, n_v, 3), got {p.shape}")
        if p.shape[0] < 2 or p.shape[1] < 2:
            raise GeometryError(f"isoparametric grid: needs at least 2x2 nodes, got {p.shape[0]}x{p.shape[1]}")
        if not np.all(np.isfinite(p)):
            raise GeometryError("isoparametric grid: non-finite node coordinates")
        object.__setattr__(self, "nodes", p)

    @property
    def shape(self) -> tuple[int, int]:
        return int(self.nodes.shape[0]), int(self.nodes.shape[1])

    @property
    def vertices(self) -> np.ndarray:
        """(n_u*n_v, 3) mm; vertex ``i * n_v + j`` is node ``(i, j)``."""
        return self.nodes.reshape(-1, 3)

    def index(self, i: np.ndarray | int, j: np.ndarray | int) -> np.ndarray:
        """Vertex index of node ``(i, j)``."""
        return np.asarray(i) * self.shape[1] + np.asarray(j)

    def quads(self) -> np.ndarray:
        """(Q, 4) vertex indices of the grid quads, counter-clockwise when u is +x and v is +y."""
        nu, nv = self.shape
        i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
        i, j = i.ravel(), j.ravel()
        return np.stack([self.index(i, j), self.index(i + 1, j), self.index(i + 1, j + 1), self.index(i, j + 1)], 1)

    def faces(self) -> np.ndarray:
        """(2Q, 3) triangles, two per quad, split along alternating diagonals (counter-clockwise)."""
        q = self.quads()
        nv = self.shape[1]
        i = q[:, 0] // nv
        j = q[:, 0] % nv
        flip = (i + j) % 2 == 1
        t1 = np.where(flip[:, None], q[:, [0, 1, 3]], q[:, [0, 1, 2]])
        t2 = np.where(flip[:, None], q[:, [1, 2, 3]], q[:, [0, 2, 3]])
        return np.concatenate([t1, t2])

    def normals(self) -> np.ndarray:
        """(n_u, n_v, 3) unit surface normals, ``d/du x d/dv`` by finite differences of the nodes."""
        du = np.gradient(self.nodes, axis=0)
        dv = np.gradient(self.nodes, axis=1)
        n = np.cross(du, dv)
        norm = np.linalg.norm(n, axis=2, keepdims=True)
        if np.any(norm <= 0):
            raise GeometryError("isoparametric grid: degenerate node spacing (zero normal)")
        return n / norm

    def corner_angles(self) -> np.ndarray:
        """(4Q, 3) angle triples ``(o, a, b)``: at each quad corner ``o``, the angle from ``a`` to ``b``.

        These are the angles between the u- and v-curves at every node (the paper's angular
        term); counter-clockwise positive in a correctly oriented development.
        """
        q = self.quads()
        return np.concatenate([q[:, [k, (k + 1) % 4, (k + 3) % 4]] for k in range(4)])

    def curve_turns(self) -> np.ndarray:
        """(T, 3) triples ``(o, a, b)`` at every interior node of every u- and v-curve: ``b`` the node
        before ``o`` on the curve, ``a`` the node after it (for the geodesic-curvature term)."""
        nu, nv = self.shape
        out = []
        if nu >= 3:
            i, j = np.meshgrid(np.arange(1, nu - 1), np.arange(nv), indexing="ij")
            out.append(np.stack([self.index(i, j), self.index(i + 1, j), self.index(i - 1, j)], -1).reshape(-1, 3))
        if nv >= 3:
            i, j = np.meshgrid(np.arange(nu), np.arange(1, nv - 1), indexing="ij")
            out.append(np.stack([self.index(i, j), self.index(i, j + 1), self.index(i, j - 1)], -1).reshape(-1, 3))
        return np.concatenate(out) if out else np.zeros((0, 3), dtype=np.int64)
