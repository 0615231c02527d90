"""Checks that a triangle mesh can be flattened: one piece, manifold, a single boundary loop.

Every failure is a :class:`~cellctl.errors.GeometryError` with a one-line message naming the
offending face, edge or vertex.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from cellctl.errors import GeometryError

#: a triangle whose area is below this fraction of the mean triangle area counts as degenerate
DEGENERATE_AREA_FRACTION = 1e-10


def _codes(pairs: np.ndarray) -> np.ndarray:
    """One int64 per vertex pair (a, b): ``a * n + b`` - 1-D np.unique on these is much faster than
    ``np.unique(axis=0)`` on the pairs (about 10x on 15k-vertex meshes)."""
    p = pairs.astype(np.int64)
    return p[:, 0] * (int(p.max()) + 1) + p[:, 1]


def boundary_edges(faces: np.ndarray) -> np.ndarray:
    """(B, 2) directed edges used by exactly one face, in the face's winding direction."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    _, inv, counts = np.unique(_codes(np.sort(e, axis=1)), return_inverse=True, return_counts=True)
    return e[counts[inv] == 1]


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """Boundary loops as vertex index arrays, each oriented with the mesh interior on its left."""
    be = boundary_edges(faces)
    nxt: dict[int, int] = {}
    for a, b in be:
        if int(a) in nxt:
            raise GeometryError(f"mesh: non-manifold vertex {int(a)} (two boundary fans meet there)")
        nxt[int(a)] = int(b)
    loops = []
    seen: set[int] = set()
    for start in nxt:
        if start in seen:
            continue
        loop = [start]
        seen.add(start)
        v = nxt[start]
        while v != start:
            if v in seen or v not in nxt:
                raise GeometryError(f"mesh: broken boundary at vertex {v}")
            loop.append(v)
            seen.add(v)
            v = nxt[v]
        loops.append(np.array(loop, dtype=np.int64))
    return loops


def check_disk(vertices: np.ndarray, faces: np.ndarray, name: str = "mesh") -> np.ndarray:
    """Validate a disk-topology triangle mesh; return its boundary loop (interior on the left).

    ``vertices`` (n, 3) mm, ``faces`` (F, 3) vertex indices.
    """
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise GeometryError(f"{name}: expected (n, 3) vertices and (F, 3) triangles, got {v.shape} and {f.shape}")
    if len(f) == 0 or len(v) < 3:
        raise GeometryError(f"{name}: no triangles")
    if not np.all(np.isfinite(v)):
        first = int(np.flatnonzero(~np.isfinite(v).all(1))[0])
        raise GeometryError(f"{name}: non-finite vertex coordinates (vertex {first})")
    if f.min() < 0 or f.max() >= len(v):
        raise GeometryError(f"{name}: a face refers to a vertex that does not exist")
    f = f.astype(np.int64)
    rep = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    bad = rep | (area <= DEGENERATE_AREA_FRACTION * max(float(area.mean()), 1e-300))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise GeometryError(f"{name}: {int(bad.sum())} degenerate triangle(s), first face {k} "
                            f"(vertices {f[k].tolist()}, area {area[k]:.3g} mm^2)")
    used = np.zeros(len(v), bool)
    used[f.ravel()] = True
    if not used.all():
        k = int(np.flatnonzero(~used)[0])
        raise GeometryError(f"{name}: {int((~used).sum())} vertex/vertices not used by any triangle, first {k}")
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, first, counts = np.unique(_codes(key), return_index=True, return_counts=True)
    if counts.max() > 2:
        k = int(np.argmax(counts))
        raise GeometryError(f"{name}: non-manifold edge {key[first[k]].tolist()} shared by {int(counts[k])} "
                            "triangles")
    _, dfirst, dcount = np.unique(_codes(e), return_index=True, return_counts=True)
    if dcount.max() > 1:
        k = int(np.argmax(dcount))
        raise GeometryError(f"{name}: triangles not consistently oriented (edge {e[dfirst[k]].tolist()} used twice "
                            "in the same direction)")
    n = len(v)
    adj = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    ncomp, _ = connected_components(adj, directed=False)
    if ncomp > 1:
        raise GeometryError(f"{name}: {ncomp} separate pieces; flatten one connected surface at a time")
    loops = boundary_loops(f)
    if not loops:
        raise GeometryError(f"{name}: closed surface (no boundary); it needs a cut before it can be flattened")
    if len(loops) > 1:
        sizes = sorted((len(lp) for lp in loops), reverse=True)
        raise GeometryError(f"{name}: {len(loops)} boundary loops (holes; loop sizes {sizes[:5]} vertices); "
                            "only a disk (one boundary loop) can be flattened")
    euler = n - len(counts) + len(f)
    if euler != 1:
        raise GeometryError(f"{name}: not a disk (Euler characteristic {euler}, handles present)")
    return loops[0]
