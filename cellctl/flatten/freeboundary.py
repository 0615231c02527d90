"""Free-boundary starting layouts for any disk-topology mesh: LSCM, with a Tutte fallback.

* :func:`lscm` - least-squares conformal map (Levy et al. 2002): per triangle, the Cauchy-Riemann
  residual ``sqrt(A) * (grad v - rot90(grad u))`` in the triangle's own plane, two boundary vertices
  pinned, solved on scipy.sparse; then scaled so the flat area equals the 3D area.
* :func:`arap` - as-rigid-as-possible local/global iterations, optionally with a fold-free step;
* :func:`tutte` - boundary on a circle (by arc length), interior vertices at the average of their
  neighbours: provably fold-free (Tutte/Floater), used when LSCM folds;
* SLIM (:mod:`cellctl.flatten.slim`, symmetric Dirichlet) when the start has nearly collapsed triangles.
Lengths mm.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from cellctl.flatten.energy import signed_areas
from cellctl.flatten.slim import Slim
from cellctl.flatten.solve import max_fold_free_step


def local_frames(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per triangle, 2D coordinates (F, 3, 2) of its corners in its own plane, and areas (F,)."""
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    e1 = p1 - p0
    e2 = p2 - p0
    l1 = np.linalg.norm(e1, axis=1)
    ex = e1 / l1[:, None]
    x2 = np.einsum("ij,ij->i", e2, ex)
    y2 = np.linalg.norm(np.cross(ex, e2), axis=1)
    loc = np.zeros((len(f), 3, 2))
    loc[:, 1, 0] = l1
    loc[:, 2, 0] = x2
    loc[:, 2, 1] = y2
    return loc, 0.5 * l1 * y2


def _area_scale(v: np.ndarray, f: np.ndarray, x: np.ndarray) -> np.ndarray:
    a3 = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum()
    a2 = signed_areas(x, f).sum()
    if a2 < 0:
        x = x * np.array([-1.0, 1.0])
        a2 = -a2
    return (x - x.mean(0)) * np.sqrt(a3 / a2)


def lscm(vertices: np.ndarray, faces: np.ndarray, boundary: np.ndarray) -> np.ndarray:
    """Least-squares conformal layout (n, 2) mm of a disk mesh; ``boundary`` its boundary loop."""
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    n, nf = len(v), len(f)
    loc, area = local_frames(v, f)
    grads = np.empty((nf, 3, 2))
    for j in range(3):
        e = loc[:, (j + 2) % 3] - loc[:, (j + 1) % 3]
        grads[:, j] = np.stack([-e[:, 1], e[:, 0]], 1) / (2 * area)[:, None]
    w = np.sqrt(area)[:, None] * 1.0
    # rows 2t: d v/dx + d u/dy ; rows 2t+1: d v/dy - d u/dx   (grad v - rot90(grad u) = 0)
    rows, cols, vals = [], [], []
    t = np.arange(nf)
    for j in range(3):
        gx, gy = grads[:, j, 0] * w[:, 0], grads[:, j, 1] * w[:, 0]
        vj = f[:, j]
        rows += [2 * t, 2 * t, 2 * t + 1, 2 * t + 1]
        cols += [n + vj, vj, n + vj, vj]
        vals += [gx, gy, gy, -gx]
    a = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(2 * nf, 2 * n))
    b0 = int(boundary[0])
    d = np.linalg.norm(v[boundary] - v[b0], axis=1)
    b1 = int(boundary[int(np.argmax(d))])
    d2 = np.linalg.norm(v[boundary] - v[b1], axis=1)
    b0 = int(boundary[int(np.argmax(d2))])
    pinned = np.array([b0, n + b0, b1, n + b1])
    pin_val = np.array([0.0, 0.0, float(np.linalg.norm(v[b1] - v[b0])), 0.0])
    free = np.setdiff1d(np.arange(2 * n), pinned)
    af = a[:, free].tocsc()
    rhs = -(a[:, pinned] @ pin_val)
    sol = spla.splu((af.T @ af).tocsc(), permc_spec="MMD_AT_PLUS_A",
                    options={"SymmetricMode": True}).solve(af.T @ rhs)
    z = np.empty(2 * n)
    z[free] = sol
    z[pinned] = pin_val
    return _area_scale(v, f, np.stack([z[:n], z[n:]], 1))


def tutte(vertices: np.ndarray, faces: np.ndarray, boundary: np.ndarray) -> np.ndarray:
    """Fold-free Tutte layout (n, 2) mm: boundary on a circle by arc length, uniform weights."""
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    n = len(v)
    seg = np.linalg.norm(v[np.roll(boundary, -1)] - v[boundary], axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)[:-1]]) / seg.sum()
    circle = np.stack([np.cos(2 * np.pi * s), np.sin(2 * np.pi * s)], 1) * seg.sum() / (2 * np.pi)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    adj = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    adj = ((adj + adj.T) > 0).astype(float)
    lap = sp.diags(np.asarray(adj.sum(1)).ravel()) - adj
    inner = np.setdiff1d(np.arange(n), boundary)
    x = np.zeros((n, 2))
    x[boundary] = circle
    if len(inner):
        lii = lap[inner][:, inner].tocsc()
        rhs = -(lap[inner][:, boundary] @ circle)
        x[inner] = spla.splu(lii, permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True}).solve(rhs)
    return _area_scale(v, f, x)


def arap(vertices: np.ndarray, faces: np.ndarray, x0: np.ndarray, iterations: int = 30,
         fold_free: bool = False) -> np.ndarray:
    """As-rigid-as-possible layout (n, 2) mm (Liu et al. 2008 local/global) from ``x0`` (n, 2) mm.

    Local step: each triangle's best rotation (closed form in 2D) from its own plane to the layout; global step:
    the cotangent-Laplacian system (factored once, vertex 0 pinned). Plain ARAP may fold; with
    ``fold_free`` (and a fold-free ``x0``) each global step is taken only as far as no triangle folds
    (90 % of the first signed-area root along it), so the result stays fold-free.
    """
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    n = len(v)
    loc, _ = local_frames(v, f)
    cot = np.empty((len(f), 3))
    for k in range(3):                       # weight of the edge opposite corner k
        a = loc[:, (k + 1) % 3] - loc[:, k]
        b = loc[:, (k + 2) % 3] - loc[:, k]
        cot[:, k] = 0.5 * (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]) / np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    ei = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    ej = np.concatenate([f[:, 2], f[:, 0], f[:, 1]])
    w = np.concatenate([cot[:, 0], cot[:, 1], cot[:, 2]])
    lap = sp.coo_matrix((np.concatenate([w, w, -w, -w]), (np.concatenate([ei, ej, ei, ej]),
                        np.concatenate([ei, ej, ej, ei]))), shape=(n, n)).tocsc()
    free = np.arange(1, n)
    solver = spla.splu(lap[free][:, free].tocsc(), permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True})
    edges_loc = np.stack([loc[:, (k + 2) % 3] - loc[:, (k + 1) % 3] for k in range(3)], 1)   # (F, 3, 2)
    x = np.array(x0, dtype=float)
    for _ in range(iterations):
        edges_x = np.stack([x[f[:, (k + 2) % 3]] - x[f[:, (k + 1) % 3]] for k in range(3)], 1)
        # closest rotation to cov = sum w * e_x e_loc^T: in 2D its angle is atan2(c10 - c01, c00 + c11)
        c00 = np.einsum("fk,fk,fk->f", cot, edges_x[:, :, 0], edges_loc[:, :, 0])
        c01 = np.einsum("fk,fk,fk->f", cot, edges_x[:, :, 0], edges_loc[:, :, 1])
        c10 = np.einsum("fk,fk,fk->f", cot, edges_x[:, :, 1], edges_loc[:, :, 0])
        c11 = np.einsum("fk,fk,fk->f", cot, edges_x[:, :, 1], edges_loc[:, :, 1])
        ang = np.arctan2(c10 - c01, c00 + c11)
        cs, sn = np.cos(ang)[:, None], np.sin(ang)[:, None]
        rot_e = np.stack([cs * edges_loc[:, :, 0] - sn * edges_loc[:, :, 1],
                          sn * edges_loc[:, :, 0] + cs * edges_loc[:, :, 1]], 2) * cot[:, :, None]
        rhs = np.zeros((n, 2))
        for k in range(3):
            for dim in range(2):
                rhs[:, dim] += np.bincount(f[:, (k + 2) % 3], rot_e[:, k, dim], minlength=n)
                rhs[:, dim] -= np.bincount(f[:, (k + 1) % 3], rot_e[:, k, dim], minlength=n)
        xn = x.copy()
        xn[free] = solver.solve(rhs[free] - lap[free][:, [0]] @ x[[0]])
        if fold_free:
            step = xn - x
            t = min(1.0, 0.9 * max_fold_free_step(f, x, step))
            xn = x + t * step
            for _ in range(30):                       # round-off guard at the fold limit
                if np.all(signed_areas(xn, f) > 0):
                    break
                t *= 0.5
                xn = x + t * step
            else:
                break
        x = xn
    return x


#: a start whose symmetric Dirichlet energy exceeds this multiple of the isometric minimum (4 x area)
#: has nearly collapsed triangles that pin the energy minimisation against the fold barrier: SLIM first
SLIM_THRESHOLD = 100.0


def free_boundary_start(vertices: np.ndarray, faces: np.ndarray, boundary: np.ndarray,
                        score: Callable[[np.ndarray], float] | None = None,
                        slim_iterations: int = 12) -> tuple[np.ndarray, str]:
    """A fold-free start, returns (x, method name): LSCM (the Tutte layout if LSCM folds), then ARAP
    iterations from it, kept if they fold nothing and ``score(x)`` (lower is better; default none:
    ARAP preferred) says they are better. If the layout's symmetric Dirichlet energy is above
    :data:`SLIM_THRESHOLD` x its minimum (nearly collapsed triangles; checked before ARAP too, which
    does not mend them), SLIM iterations (locally injective) from the better of it and the Tutte
    layout follow."""
    f = np.asarray(faces)
    loc, area = local_frames(np.asarray(vertices, dtype=float), f)
    slim = Slim(loc, area, f, len(vertices))
    ideal = 4.0 * float(area.sum())
    x = lscm(vertices, faces, boundary)
    name = "lscm"
    if not np.all(signed_areas(x, f) > 0):
        x, name = tutte(vertices, faces, boundary), "tutte"
    if slim.energy(x) <= SLIM_THRESHOLD * ideal:
        xa = arap(vertices, faces, x)
        if np.all(signed_areas(xa, f) > 0) and (score is None or score(xa) < score(x)):
            x, name = xa, f"arap (from {name})"
        # (a fold-free ARAP variant, arap(..., fold_free=True), ends with triangles pressed against the
        # fold limit, from which the energy minimisation cannot move: measured worse on bff_face/cowhead)
        if slim.energy(x) <= SLIM_THRESHOLD * ideal:
            return x, name
    if name != "tutte":
        xt = tutte(vertices, faces, boundary)
        if slim.energy(xt) < slim.energy(x):
            x, name = xt, "tutte"
    x, history = slim.run(x, slim_iterations, rtol=1e-3)
    return x, f"slim {len(history) - 1} iterations (from {name})"
