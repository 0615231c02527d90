"""Darts under a material stretch limit: cut the surface where the sheet cannot stretch enough.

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
Each dart's two sides get matching seam marks (short ticks across the cut at equal 3D arc length on
both sides) so the pieces can be joined. Lengths mm.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from cellctl.flatten.energy import mesh_edges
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


def cut_mesh(vertices: np.ndarray, faces: np.ndarray, paths: list[list[int]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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


def _length(v: np.ndarray, path: list[int]) -> float:
    return float(np.linalg.norm(np.diff(v[path], axis=0), axis=1).sum())


def regular_darts(vertices: np.ndarray, faces: np.ndarray, limit: float,
                  flatten: Callable[[np.ndarray, np.ndarray], object],
                  strain: Callable[[object], tuple[np.ndarray, np.ndarray]],
                  counts: tuple[int, ...] = (2, 3, 4, 6, 8, 12, 16, 20, 24),
                  fractions: tuple[float, ...] = (0.4, 0.55, 0.7, 0.85, 0.95),
                  first: object = None) -> DartResult:
    """``n`` darts evenly spaced along the boundary (the first at the boundary point nearest the worst
    strain of the uncut layout), all ``fraction`` of the way to the centre: the layouts are tried in
    order of growing cut length (``n * fraction``) and the first within ``limit`` is returned, else
    the one with the lowest maximum strain. ``first``: the uncut mesh's flattening, if already done."""
    v0 = np.asarray(vertices, dtype=float)
    f0 = np.asarray(faces, dtype=np.int64)
    dist0, src0, b0 = _boundary_info(v0, f0)
    centre = int(np.argmax(dist0))
    loop = boundary_loops(f0)[0]
    seg = np.linalg.norm(v0[np.roll(loop, -1)] - v0[loop], axis=1)
    perimeter = float(seg.sum())
    arc = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
    base = flatten(v0, f0) if first is None else first
    edges, eps = strain(base)
    worst = float(np.abs(eps).max())
    best = DartResult(v0, f0, np.arange(len(v0)), flattening=base,
                      history=[{"darts": 0, "max_strain_pct": worst * 100, "cut_length_mm": 0.0}])
    if worst <= limit:
        return best
    phase = arc[int(np.flatnonzero(loop == src0[edges[int(np.argmax(np.abs(eps)))][0]])[0])]
    best_max = worst
    for n, fr in sorted(((n, fr) for n in counts for fr in fractions), key=lambda c: (c[0] * c[1], c[0])):
        if n > len(loop) // 3:
            continue
        full: list[list[int]] = []
        for k in range(n):
            target = (phase + k * perimeter / n) % perimeter
            start = int(loop[int(np.argmin(_circular(arc, target, perimeter)))])
            path = _dart_path(v0, f0, start, centre, b0, {q for p in full for q in p})
            if path:
                full.append(path)
        cuts = [_truncate(v0, p, fr) for p in full]
        vc, fc, oc = cut_mesh(v0, f0, cuts)
        fl = flatten(vc, fc)
        m = float(np.abs(strain(fl)[1]).max())
        length = sum(_length(v0, c) for c in cuts)
        best.history.append({"darts": len(cuts), "fraction": fr, "max_strain_pct": m * 100, "cut_length_mm": length})
        if m < best_max:
            best_max = m
            best = DartResult(vc, fc, oc, [Dart([int(i) for i in c], _length(v0, c)) for c in cuts], fl,
                              best.history)
        if m <= limit:
            break
    return best


def propose_darts(vertices: np.ndarray, faces: np.ndarray, limit: float,
                  flatten: Callable[[np.ndarray, np.ndarray], object],
                  strain: Callable[[object], tuple[np.ndarray, np.ndarray]],
                  max_darts: int = 24, first_fraction: float = 0.5, step_fraction: float = 0.2,
                  max_fraction: float = 0.95, first: object = None) -> DartResult:
    """Greedy darts until the max ``|strain|`` is at most ``limit`` (fraction) or ``max_darts``.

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
    for _ in range(4 * max_darts):
        edges, eps = strain(res.flattening)
        worst = float(np.abs(eps).max())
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
        res = DartResult(vc, fc, oc, [Dart([int(i) for i in c], _length(v0, c)) for c in cuts],
                         flatten(vc, fc), res.history)
    return res


def seam_marks(flat: np.ndarray, vertices: np.ndarray, origin: np.ndarray, dart: Dart,
               spacing: float, tick: float) -> list[np.ndarray]:
    """Matching ticks (open 2-point polylines, flat mm) on both sides of a dart, at every ``spacing``
    mm of 3D arc length from its mouth: the same arc length on each side, so joined edges line up."""
    marks = []
    path = dart.path
    s3 = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(vertices[path], axis=0), axis=1))])
    for side in _sides(origin, path):
        pts = flat[side]
        for s in np.arange(0.0, s3[-1] - 0.25 * spacing, spacing):
            k = min(int(np.searchsorted(s3, s, side="right")) - 1, len(path) - 2)
            t = (s - s3[k]) / max(s3[k + 1] - s3[k], 1e-12)
            p = (1 - t) * pts[k] + t * pts[k + 1]
            d = pts[k + 1] - pts[k]
            nrm = np.array([-d[1], d[0]]) / max(np.linalg.norm(d), 1e-12)
            marks.append(np.array([p - 0.5 * tick * nrm, p + 0.5 * tick * nrm]))
    return marks


def _sides(origin: np.ndarray, path: list[int]) -> list[list[int]]:
    """The two vertex chains (cut-mesh indices) along a dart: each path vertex's copies, tip shared."""
    copies = [np.flatnonzero(origin == p) for p in path]
    a = [int(c[0]) for c in copies[:-1]] + [int(copies[-1][0])]
    b = [int(c[-1]) for c in copies[:-1]] + [int(copies[-1][0])]
    return [a, b]
