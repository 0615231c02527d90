"""The flattening energy: distance deformation between nodes plus angular distortion at nodes.

Residuals (all dimensionless, relative):

* distance, one per node pair (mesh edge) ``e = (a, b)`` with 3D length ``L_e`` (mm):
  ``r_e = w_d * (|x_a - x_b| - L_e) / L_e`` or, with ``log_strain``, ``w_d * log(|x_a - x_b| / L_e)``
  (the same to first order; symmetric in stretch and compression, so a strongly curved mesh cannot
  lower its energy by collapsing triangles - used for general meshes);
* curve turning (optional, grids), one per interior node of each isoparametric curve ``(o, a, b)``
  (``b`` before ``o``, ``a`` after it): ``w_t * (turn - T_t)`` (rad), ``turn`` the signed planar angle
  from ``x_o - x_b`` to ``x_a - x_o`` and ``T_t`` the same angle between the chords' projections on the
  tangent plane at ``o`` - the geodesic-curvature preservation of the seed paper;
* angle, one per angle triple ``(o, a, b)`` with 3D angle ``T`` (rad) between the segments
  ``o->a`` and ``o->b``: ``r = w_a * (theta - T) / T`` where ``theta`` is the *signed*
  counter-clockwise planar angle from ``x_a - x_o`` to ``x_b - x_o`` (so a folded corner is a
  large residual, never a small one).

The energy is ``0.5 * sum(r**2)``; its Jacobian is analytic and sparse (4 entries per
distance row, 6 per angle row) over the unknowns ``x.ravel() = [x0, y0, x1, y1, ...]`` (mm).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from cellctl.errors import GeometryError


def angle_3d(p: np.ndarray, triples: np.ndarray) -> np.ndarray:
    """Unsigned angles (rad) at ``p[o]`` between ``p[a]-p[o]`` and ``p[b]-p[o]``; p (n, 3) mm."""
    u = p[triples[:, 1]] - p[triples[:, 0]]
    v = p[triples[:, 2]] - p[triples[:, 0]]
    return np.arctan2(np.linalg.norm(np.cross(u, v), axis=1), np.einsum("ij,ij->i", u, v))


def signed_angle_2d(x: np.ndarray, triples: np.ndarray) -> np.ndarray:
    """Signed counter-clockwise angles (rad) at ``x[o]`` from ``x[a]-x[o]`` to ``x[b]-x[o]``; x (n, 2) mm."""
    u = x[triples[:, 1]] - x[triples[:, 0]]
    v = x[triples[:, 2]] - x[triples[:, 0]]
    return np.arctan2(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0], np.einsum("ij,ij->i", u, v))


def tangent_turn_3d(p: np.ndarray, normals: np.ndarray, turns: np.ndarray) -> np.ndarray:
    """Signed turning angles (rad) at ``p[o]`` from ``p[o]-p[b]`` to ``p[a]-p[o]``, both projected on
    the tangent plane (unit ``normals[o]``); positive counter-clockwise about the normal."""
    o, a, b = turns[:, 0], turns[:, 1], turns[:, 2]
    n = normals[o]
    d1 = p[o] - p[b]
    d2 = p[a] - p[o]
    d1 = d1 - np.einsum("ij,ij->i", d1, n)[:, None] * n
    d2 = d2 - np.einsum("ij,ij->i", d2, n)[:, None] * n
    return np.arctan2(np.einsum("ij,ij->i", np.cross(d1, d2), n), np.einsum("ij,ij->i", d1, d2))


def turn_2d(x: np.ndarray, turns: np.ndarray) -> np.ndarray:
    """Signed planar turning angles (rad) at ``x[o]`` from ``x[o]-x[b]`` to ``x[a]-x[o]``."""
    d1 = x[turns[:, 0]] - x[turns[:, 2]]
    d2 = x[turns[:, 1]] - x[turns[:, 0]]
    return np.arctan2(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0], np.einsum("ij,ij->i", d1, d2))


def signed_areas(x: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Signed areas (mm^2) of the planar triangles; positive when counter-clockwise."""
    a, b, c = x[faces[:, 0]], x[faces[:, 1]], x[faces[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def mesh_edges(faces: np.ndarray) -> np.ndarray:
    """(E, 2) unique undirected edges (sorted pairs) of a triangle list."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1).astype(np.int64)
    n = int(e.max()) + 1 if len(e) else 1
    code = np.unique(e[:, 0] * n + e[:, 1])                  # 1-D unique: much faster than axis=0
    return np.stack([code // n, code % n], 1)


@dataclass(frozen=True)
class Energy:
    """A flattening problem: targets measured on the 3D mesh, evaluated on a planar layout.

    ``edges`` (E, 2) with 3D lengths ``lengths`` (mm); ``triples`` (A, 3) with 3D angles
    ``angles`` (rad); ``faces`` (F, 3) counter-clockwise, used for the fold check.
    """

    n_vertices: int
    edges: np.ndarray
    lengths: np.ndarray
    triples: np.ndarray
    angles: np.ndarray
    faces: np.ndarray
    w_dist: float = 1.0
    w_angle: float = 0.1
    log_strain: bool = False
    turns: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.int64))
    turn_targets: np.ndarray = field(default_factory=lambda: np.zeros(0))
    w_turn: float = 0.0

    @classmethod
    def build(cls, vertices: np.ndarray, faces: np.ndarray, triples: np.ndarray | None = None,
              w_dist: float = 1.0, w_angle: float = 0.1, log_strain: bool = False,
              turns: np.ndarray | None = None, normals: np.ndarray | None = None,
              w_turn: float = 0.0) -> "Energy":
        """Targets from 3D ``vertices`` (n, 3) mm: all triangle edges, and ``triples`` (default:
        every triangle corner) for the angular term; optional curve ``turns`` (T, 3) with unit vertex
        ``normals`` (n, 3) for the turning term (weight ``w_turn``)."""
        v = np.asarray(vertices, dtype=float)
        f = np.asarray(faces, dtype=np.int64)
        if triples is None:
            triples = np.concatenate([f[:, [0, 1, 2]], f[:, [1, 2, 0]], f[:, [2, 0, 1]]])
        edges = mesh_edges(f)
        lengths = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
        angles = angle_3d(v, triples)
        if np.any(lengths <= 0):
            k = int(np.argmin(lengths))
            raise GeometryError(f"mesh: zero-length edge between vertices {edges[k, 0]} and {edges[k, 1]}")
        if np.any(angles <= 0):
            k = int(np.argmin(angles))
            raise GeometryError(f"mesh: degenerate (zero) angle at vertex {triples[k, 0]}")
        if turns is None or normals is None or len(turns) == 0:
            turns_arr, targets = np.zeros((0, 3), dtype=np.int64), np.zeros(0)
        else:
            turns_arr = np.asarray(turns, dtype=np.int64)
            targets = tangent_turn_3d(v, np.asarray(normals, dtype=float), turns_arr)
        return cls(len(v), edges, lengths, np.asarray(triples, dtype=np.int64), angles, f, w_dist, w_angle,
                   log_strain, turns_arr, targets, w_turn)

    @property
    def n_residuals(self) -> int:
        return len(self.edges) + len(self.triples) + (len(self.turns) if self.w_turn > 0 else 0)

    def turn_error(self, x: np.ndarray) -> np.ndarray:
        """Signed turning-angle error (rad) at each curve node: planar minus tangent-plane angle."""
        return turn_2d(x, self.turns) - self.turn_targets

    def distance_strain(self, x: np.ndarray) -> np.ndarray:
        """Signed relative length change ``(l - L) / L`` per edge (dimensionless)."""
        d = x[self.edges[:, 0]] - x[self.edges[:, 1]]
        return np.linalg.norm(d, axis=1) / self.lengths - 1.0

    def angle_error(self, x: np.ndarray) -> np.ndarray:
        """Signed relative angle change ``(theta - T) / T`` per triple (dimensionless)."""
        return signed_angle_2d(x, self.triples) / self.angles - 1.0

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """Residual vector (E + A,) for the layout ``x`` (n, 2) mm."""
        if self.log_strain:
            d = x[self.edges[:, 0]] - x[self.edges[:, 1]]
            with np.errstate(divide="ignore"):
                dist = np.log(np.linalg.norm(d, axis=1) / self.lengths)
        else:
            dist = self.distance_strain(x)
        parts = [self.w_dist * dist, self.w_angle * self.angle_error(x)]
        if self.w_turn > 0 and len(self.turns):
            parts.append(self.w_turn * self.turn_error(x))
        return np.concatenate(parts)

    def cost(self, x: np.ndarray) -> float:
        r = self.residuals(x)
        return 0.5 * float(np.einsum("i,i->", r, r))   # not BLAS: its threads spin on a busy machine

    def jacobian(self, x: np.ndarray) -> sp.csr_matrix:
        """Analytic sparse Jacobian (E + A, 2n) of :meth:`residuals` at ``x`` (n, 2) mm."""
        e = self.edges
        ne, na = len(e), len(self.triples)
        d = x[e[:, 0]] - x[e[:, 1]]
        ln = np.linalg.norm(d, axis=1)
        ln = np.where(ln > 0, ln, 1e-300)
        scale = 1.0 / (ln * ln) if self.log_strain else 1.0 / (self.lengths * ln)
        g = (self.w_dist * scale)[:, None] * d                          # d r / d x_a ; d r / d x_b = -g
        rows_d = np.repeat(np.arange(ne), 4)
        cols_d = np.stack([2 * e[:, 0], 2 * e[:, 0] + 1, 2 * e[:, 1], 2 * e[:, 1] + 1], 1).ravel()
        vals_d = np.stack([g[:, 0], g[:, 1], -g[:, 0], -g[:, 1]], 1).ravel()

        t = self.triples
        u = x[t[:, 1]] - x[t[:, 0]]
        v = x[t[:, 2]] - x[t[:, 0]]
        uu = np.einsum("ij,ij->i", u, u)
        vv = np.einsum("ij,ij->i", v, v)
        s = (self.w_angle / self.angles)
        ga = np.stack([u[:, 1], -u[:, 0]], 1) * (s / uu)[:, None]      # d theta / d x_a
        gb = np.stack([-v[:, 1], v[:, 0]], 1) * (s / vv)[:, None]      # d theta / d x_b
        go = -(ga + gb)
        rows_a = ne + np.repeat(np.arange(na), 6)
        cols_a = np.stack([2 * t[:, 0], 2 * t[:, 0] + 1, 2 * t[:, 1], 2 * t[:, 1] + 1,
                           2 * t[:, 2], 2 * t[:, 2] + 1], 1).ravel()
        vals_a = np.stack([go[:, 0], go[:, 1], ga[:, 0], ga[:, 1], gb[:, 0], gb[:, 1]], 1).ravel()
        rows, cols, vals = [rows_d, rows_a], [cols_d, cols_a], [vals_d, vals_a]
        if self.w_turn > 0 and len(self.turns):
            q = self.turns
            d1 = x[q[:, 0]] - x[q[:, 2]]
            d2 = x[q[:, 1]] - x[q[:, 0]]
            g1 = np.stack([-d1[:, 1], d1[:, 0]], 1) * (self.w_turn / np.einsum("ij,ij->i", d1, d1))[:, None]
            g2 = np.stack([-d2[:, 1], d2[:, 0]], 1) * (self.w_turn / np.einsum("ij,ij->i", d2, d2))[:, None]
            go = -(g1 + g2)                                              # a: +g2, o: -g1-g2, b: +g1
            rows.append(ne + na + np.repeat(np.arange(len(q)), 6))
            cols.append(np.stack([2 * q[:, 0], 2 * q[:, 0] + 1, 2 * q[:, 1], 2 * q[:, 1] + 1,
                                  2 * q[:, 2], 2 * q[:, 2] + 1], 1).ravel())
            vals.append(np.stack([go[:, 0], go[:, 1], g2[:, 0], g2[:, 1], g1[:, 0], g1[:, 1]], 1).ravel())
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(self.n_residuals, 2 * self.n_vertices))

    def flipped(self, x: np.ndarray) -> np.ndarray:
        """Indices of faces whose planar orientation is not counter-clockwise (folded or collapsed)."""
        return np.flatnonzero(signed_areas(x, self.faces) <= 0)
