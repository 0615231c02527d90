"""Distortion re-measured from the layouts themselves, for tests: no solver or energy code involved.

The definitions are docs/flatten.md's: distance deformation per mesh edge (node pair)
``abs(l_2D - l_3D) / l_3D * 100`` (%); a flipped triangle is one whose planar orientation is not
counter-clockwise.
"""

from __future__ import annotations

import numpy as np


def mesh_edges(faces: np.ndarray) -> np.ndarray:
    """The unique node pairs (E, 2) joined by a triangle side."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.sort(np.vstack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def edge_strain_pct(vertices_3d: np.ndarray, flat: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """|l_2D - l_3D| / l_3D * 100 per mesh edge, from the 3D vertices (n, 3) and the layout (n, 2), mm."""
    e = mesh_edges(faces)
    v, x = np.asarray(vertices_3d, float), np.asarray(flat, float)[:, :2]
    l3 = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    l2 = np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1)
    return np.abs(l2 - l3) / l3 * 100.0


def flipped_triangles(flat: np.ndarray, faces: np.ndarray) -> int:
    """Triangles of the layout that are not counter-clockwise (signed area <= 0)."""
    x = np.asarray(flat, float)[:, :2]
    a, b, c = (x[np.asarray(faces)[:, k]] for k in range(3))
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    return int((cross <= 0).sum())
