"""Darts and seams under a material stretch limit: cut the surface where the sheet cannot stretch enough.

When the best flat layout still strains some edge by more than the limit (``|l_2D / l_3D - 1|``),
cuts are proposed greedily, each a dart from the boundary into the surface along mesh edges:

1. every vertex gets its geodesic distance to the boundary and its nearest boundary vertex
   (Dijkstra over the 3D edge lengths); the *centre* is the vertex farthest from the boundary;
2. the worst-strained edge's nearest boundary vertex starts a dart along the shortest interior path
   towards the centre, first ``first_fraction`` of the way; a dart whose tip region is again the
   worst is lengthened instead (by ``step_fraction``, up to ``max_fraction``);
3. the mesh is cut along the darts (the path's vertices, except the tip, are doubled; the faces on
   the path's left take the copies) and flattened again, until the maximum strain is under the limit
   or ``max_darts`` are used.

Shortest darts first and lengthening only where the strain stays keeps the total cut length low.
Where darts do not get there (a strongly curved surface: the strain gathers at the dart tips), seams
split the surface into pieces (:func:`split_to_limit`: recursive bisection of the worst piece along
the shortest interior path between its boundary point nearest the worst edge and the boundary point
half its perimeter away), each piece laid flat on its own.
Each dart's two sides get matching seam marks (:mod:`cellctl.flatten.marks`: short ticks across the cut
at equal 3D arc length on both sides) so the pieces can be joined. Lengths mm.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra

from cellctl.flatten.energy import mesh_edges
from cellctl.flatten.marks import path_length
from cellctl.flatten.topology import boundary_loops


@dataclass
class Dart:
    """A cut along the vertex path ``path`` (indices into the *uncut* mesh; ``path[0]`` on the boundary,
    ``path[-1]`` the tip), 3D length ``length_mm``."""

    path: list[int]
    length_mm: float


@dataclass
class DartResult:
    """The cut mesh (``vertices`` (m, 3) mm, ``faces``; ``origin[i]`` = the uncut vertex that vertex i
    copies), the darts, and the flattening of the cut mesh (whatever ``flatten`` returned)."""

    vertices: np.ndarray
    faces: np.ndarray
    origin: np.ndarray
    darts: list[Dart] = field(default_factory=list)
    flattening: object = None
    history: list[dict] = field(default_factory=list)


def _graph(v: np.ndarray, f: np.ndarray, allowed: np.ndarray | None = None) -> sp.csr_matrix:
    e = mesh_edges(f)
    if allowed is not None:
        e = e[allowed[e[:, 0]] & allowed[e[:, 1]]]
    w = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    n = len(v)
    return sp.coo_matrix((np.concatenate([w, w]), (np.concatenate([e[:, 0], e[:, 1]]),
                          np.concatenate([e[:, 1], e[:, 0]]))), shape=(n, n)).tocsr()


def cut_mesh(vertices: np.ndarray, faces: np.ndarray,
             paths: list[list[int]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cut a disk mesh along vertex-disjoint paths, each from a boundary vertex into the interior (its
    vertices but the tip are doubled; the faces on the path's left take the copies). Returns
    (vertices, faces, origin) of the cut mesh, ``origin[i]`` the input vertex that vertex i copies."""
    v = np.asarray(vertices, dtype=float)
    f = np.array(faces, dtype=np.int64)
    directed = {(int(f[t, k]), int(f[t, (k + 1) % 3])): t for t in range(len(f)) for k in range(3)}
    n = len(v)
    copies: list[int] = []
    changes: list[tuple[list[int], int, int]] = []
    for path in paths:
        for i, p in enumerate(path[:-1]):
            nxt, prev = path[i + 1], (path[i - 1] if i > 0 else None)
            left, q = [], nxt       # CCW around p from the edge p->nxt to the edge towards prev (or the boundary)
            for _ in range(len(f)):
                t = directed.get((p, q))
                if t is None:
                    break
                left.append(t)
                r = int(f[t, (int(np.flatnonzero(f[t] == p)[0]) + 2) % 3])
                if r == prev:
                    break
                q = r
            changes.append((left, p, n + len(copies)))
            copies.append(p)
    for left, p, c in changes:
        for t in left:
            f[t][f[t] == p] = c
    origin = np.concatenate([np.arange(n), np.array(copies, dtype=np.int64)])
    return (np.vstack([v, v[copies]]) if copies else v.copy()), f, origin


def _boundary_info(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Geodesic distance to the boundary and nearest boundary vertex per vertex; the boundary vertices."""
    b = np.concatenate(boundary_loops(f))
    dist, _, src = dijkstra(_graph(v, f), indices=b, min_only=True, return_predecessors=True)
    return dist, src, b


def _dart_path(v: np.ndarray, f: np.ndarray, start: int, centre: int, boundary: np.ndarray,
               taken: set[int]) -> list[int]:
    """Shortest path from the boundary vertex ``start`` through interior vertices not ``taken`` (by
    other darts) to ``centre``, or to the reachable vertex nearest to it."""
    allowed = np.ones(len(v), bool)
    allowed[boundary] = False
    allowed[list(taken)] = False
    allowed[start] = True
    d, pred = dijkstra(_graph(v, f, allowed), indices=start, return_predecessors=True)
    ok = np.flatnonzero(np.isfinite(d))
    end = centre if np.isfinite(d[centre]) else int(ok[np.argmin(np.linalg.norm(v[ok] - v[centre], axis=1))])
    path = [end]
    while path[-1] != start and pred[path[-1]] >= 0:
        path.append(int(pred[path[-1]]))
    return path[::-1] if path[-1] == start and len(path) >= 2 else []


def _truncate(v: np.ndarray, path: list[int], fraction: float) -> list[int]:
    seg = np.linalg.norm(np.diff(v[path], axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    k = int(np.searchsorted(s, fraction * s[-1]))
    return path[:max(2, min(k + 1, len(path)))]


def _circular(a: np.ndarray, b: float, perimeter: float) -> np.ndarray:
    gap = np.abs(np.asarray(a, dtype=float) - b)
    return np.minimum(gap, perimeter - gap)


def _clear(mouths: np.ndarray, at: float, perimeter: float, spacing: float) -> bool:
    return not len(mouths) or float(_circular(mouths, at, perimeter).min()) >= spacing


def propose_darts(vertices: np.ndarray, faces: np.ndarray, limit: float,
                  flatten: Callable[[np.ndarray, np.ndarray], object],
                  strain: Callable[[object], tuple[np.ndarray, np.ndarray]],
                  max_darts: int = 24, first_fraction: float = 0.5, step_fraction: float = 0.2,
                  max_fraction: float = 0.95, first: object = None) -> DartResult:
    """Greedy darts until the max ``|strain|`` is at most ``limit`` (fraction) or ``max_darts``;
    returns the state with the lowest maximum strain seen.

    ``flatten(vertices, faces)`` lays a (cut) mesh flat; ``strain(result)`` returns its edges (E, 2)
    and their signed strains (E,). The uncut mesh is flattened first (or ``first`` given); darts are
    added one at a time.
    """
    v0 = np.asarray(vertices, dtype=float)
    f0 = np.asarray(faces, dtype=np.int64)
    dist0, src0, b0 = _boundary_info(v0, f0)
    centre = int(np.argmax(dist0))
    reach = float(dist0[centre])
    loop = boundary_loops(f0)[0]
    seg = np.linalg.norm(v0[np.roll(loop, -1)] - v0[loop], axis=1)
    perimeter = float(seg.sum())
    arc = np.zeros(len(v0))
    arc[loop] = np.concatenate([[0.0], np.cumsum(seg)[:-1]])    # arc length of each boundary vertex
    fractions: list[float] = []
    full_paths: list[list[int]] = []
    res = DartResult(v0, f0, np.arange(len(v0)), flattening=flatten(v0, f0) if first is None else first)
    best, best_worst = res, np.inf
    for _ in range(2 * max_darts):
        edges, eps = strain(res.flattening)
        worst = float(np.abs(eps).max())
        if worst < best_worst:
            best, best_worst = res, worst
        if len(res.history) > 6 and worst > 0.95 * min(h["max_strain_pct"] for h in res.history[:-6]) / 100:
            break                                            # stalled: no 5 % gain in six steps
        res.history.append({"darts": len(res.darts), "max_strain_pct": worst * 100,
                            "cut_length_mm": sum(d.length_mm for d in res.darts)})
        if worst <= limit:
            break
        tips = [_truncate(v0, p, fr)[-1] for p, fr in zip(full_paths, fractions)]
        mouths = np.array([arc[p[0]] for p in full_paths])
        spacing = perimeter / (3.0 * (len(full_paths) + 1))
        acted = False
        for k in np.argsort(-np.abs(eps))[:500]:               # the worst edges first
            at = int(res.origin[edges[k][0]])                  # in uncut indices
            gaps = [float(np.linalg.norm(v0[at] - v0[t])) for t in tips]
            if gaps and min(gaps) < 0.2 * reach:              # the strain sits at a dart's tip: lengthen it
                i = int(np.argmin(gaps))
                if fractions[i] < max_fraction:
                    fractions[i] = min(max_fraction, fractions[i] + step_fraction)
                    acted = True
                    break
                continue
            start = int(src0[at])
            if not _clear(mouths, arc[start], perimeter, spacing):
                # the strain lies along a dart: try a new dart beside it, a spacing away on the strained side
                m = mouths[int(np.argmin(_circular(mouths, arc[start], perimeter)))]
                beside = [int(loop[np.argmin(_circular(arc[loop], (m + sgn * 1.01 * spacing) % perimeter,
                                                       perimeter))]) for sgn in (1, -1)]
                start = min(beside, key=lambda q: float(np.linalg.norm(v0[q] - v0[at])))
            clear = _clear(mouths, arc[start], perimeter, spacing)
            if len(full_paths) < max_darts and clear:
                path = _dart_path(v0, f0, start, centre, b0, {q for p in full_paths for q in p})
                if path:
                    full_paths.append(path)
                    fractions.append(first_fraction)
                    acted = True
                    break
        if not acted:
            break
        cuts = [_truncate(v0, p, fr) for p, fr in zip(full_paths, fractions)]
        vc, fc, oc = cut_mesh(v0, f0, cuts)
        res = DartResult(vc, fc, oc, [Dart([int(i) for i in c], path_length(v0, c)) for c in cuts],
                         flatten(vc, fc), res.history)
    else:
        edges, eps = strain(res.flattening)
        if float(np.abs(eps).max()) < best_worst:
            best = res
    return best


@dataclass
class Pieces:
    """The surface split along seams into pieces: per piece its vertex indices into the uncut mesh
    (``vertex_sets``) and faces in the piece's own indices; the seams as vertex paths (uncut
    indices, boundary to centre); each piece's flattening (whatever ``flatten`` returned)."""

    vertex_sets: list[np.ndarray]
    faces: list[np.ndarray]
    seams: list[list[int]]
    flattenings: list[object] = field(default_factory=list)
    max_strain: float = np.inf
    history: list[dict] = field(default_factory=list)


def split_pieces(faces: np.ndarray, seams: list[list[int]]) -> list[np.ndarray]:
    """Face index sets of the pieces a mesh falls into when cut along the ``seams`` (vertex paths):
    faces sharing an edge that is not on a seam stay together."""
    f = np.asarray(faces, dtype=np.int64)
    cut = {tuple(sorted((int(a), int(b)))) for s in seams for a, b in zip(s[:-1], s[1:])}
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = np.sort(e, axis=1)
    t = np.tile(np.arange(len(f)), 3)
    order = np.lexsort((key[:, 1], key[:, 0]))
    k, t = key[order], t[order]
    same = np.all(k[1:] == k[:-1], axis=1)
    keep = np.array([tuple(p) not in cut for p in k[:-1][same]], dtype=bool)
    a, b = t[:-1][same][keep], t[1:][same][keep]
    adj = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(len(f), len(f)))
    n, labels = connected_components(adj, directed=False)
    return [np.flatnonzero(labels == i) for i in range(n)]


def split_to_limit(vertices: np.ndarray, faces: np.ndarray, limit: float,
                   flatten: Callable[[np.ndarray, np.ndarray], object],
                   strain: Callable[[object], tuple[np.ndarray, np.ndarray]],
                   max_pieces: int = 32, first: object = None) -> Pieces:
    """Seams that split the piece: while a piece strains an edge beyond ``limit`` (and there are fewer
    than ``max_pieces``), the worst piece is cut in two along the shortest interior path from the
    boundary vertex nearest its worst edge to the boundary vertex half its perimeter away (recursive
    bisection); each piece is flattened on its own. ``first``: the whole surface's flattening."""
    v0 = np.asarray(vertices, dtype=float)
    f0 = np.asarray(faces, dtype=np.int64)
    whole = flatten(v0, f0) if first is None else first
    out = Pieces([np.arange(len(v0))], [f0], [], [whole])
    stuck: set[int] = set()

    def worst_of(fl: object) -> float:
        return float(np.abs(strain(fl)[1]).max())

    while len(out.faces) < max_pieces:
        worsts = [worst_of(fl) if i not in stuck else -1.0 for i, fl in enumerate(out.flattenings)]
        out.history.append({"pieces": len(out.faces), "max_strain_pct": max(worst_of(g) for g in out.flattenings) * 100,
                            "seam_length_mm": float(sum(path_length(v0, s) for s in out.seams))})
        i = int(np.argmax(worsts))
        if worsts[i] <= limit:
            break
        used, pf = out.vertex_sets[i], out.faces[i]
        lv = v0[used]
        loop = boundary_loops(pf)[0]
        dist, src, b = _boundary_info(lv, pf)
        edges, eps = strain(out.flattenings[i])
        a = int(src[edges[int(np.argmax(np.abs(eps)))][0]])
        seg = np.linalg.norm(lv[np.roll(loop, -1)] - lv[loop], axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
        at = arc[int(np.flatnonzero(loop == a)[0])]
        far = int(loop[int(np.argmin(_circular(arc, (at + seg.sum() / 2) % seg.sum(), seg.sum())))])
        allowed = np.ones(len(lv), bool)
        allowed[b] = False
        allowed[[a, far]] = True
        _, pred = dijkstra(_graph(lv, pf, allowed), indices=a, return_predecessors=True)
        path = [far]
        while path[-1] != a and pred[path[-1]] >= 0:
            path.append(int(pred[path[-1]]))
        parts = split_pieces(pf, [path]) if path[-1] == a and len(path) > 2 else []
        if len(parts) < 2:
            stuck.add(i)
            if len(stuck) == len(out.faces):
                break
            continue
        out.seams.append([int(used[q]) for q in path[::-1]])
        del out.vertex_sets[i], out.faces[i], out.flattenings[i]
        stuck = {j - (j > i) for j in stuck if j != i}
        for fs in parts:
            sub, local = np.unique(pf[fs], return_inverse=True)
            out.vertex_sets.append(used[sub])
            out.faces.append(local.reshape(-1, 3))
            out.flattenings.append(flatten(v0[used[sub]], out.faces[-1]))
    out.max_strain = max(worst_of(g) for g in out.flattenings)
    return out
