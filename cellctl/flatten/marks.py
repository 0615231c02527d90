"""Seam marks: matching ticks across a cut (a dart's two sides, or the edges two pieces share) at equal
3D arc length along it, so the joined edges line up; and the 3D lengths along vertex paths they are
placed by. Lengths mm.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from cellctl.flatten.darts import Dart


def path_length(v: np.ndarray, path: list[int]) -> float:
    """3D length (mm) of the vertex path ``path`` over the vertices ``v`` (n, 3) mm."""
    return float(np.linalg.norm(np.diff(v[path], axis=0), axis=1).sum())


def arc_lengths(v: np.ndarray, path: list[int]) -> np.ndarray:
    """Cumulative 3D arc length (mm) at each vertex of ``path``, 0 at ``path[0]``."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(v[path], axis=0), axis=1))])


def arc_position(s3: np.ndarray, s: float) -> tuple[int, float]:
    """Segment ``k`` (from vertex k to k + 1) and fraction ``t`` of it at arc length ``s`` mm along a
    path with the cumulative lengths ``s3`` (:func:`arc_lengths`)."""
    k = min(int(np.searchsorted(s3, s, side="right")) - 1, len(s3) - 2)
    return k, (s - s3[k]) / max(s3[k + 1] - s3[k], 1e-12)


def tick_across(a: np.ndarray, b: np.ndarray, t: float, tick: float) -> np.ndarray:
    """A seam mark: the open 2-point polyline (flat mm) ``tick`` mm long across the segment ``a``-``b``
    (flat mm) at the fraction ``t`` of it."""
    p, d = (1 - t) * a + t * b, b - a
    nrm = np.array([-d[1], d[0]]) / max(np.linalg.norm(d), 1e-12)
    return np.array([p - 0.5 * tick * nrm, p + 0.5 * tick * nrm])


def seam_marks(flat: np.ndarray, vertices: np.ndarray, origin: np.ndarray, dart: Dart,
               spacing: float, tick: float) -> list[np.ndarray]:
    """Matching ticks (open 2-point polylines, flat mm) on both sides of a dart, at every ``spacing``
    mm of 3D arc length from its mouth: the same arc length on each side, so joined edges line up."""
    marks = []
    path = dart.path
    s3 = arc_lengths(vertices, path)
    for side in _sides(origin, path):
        pts = flat[side]
        for s in np.arange(0.0, s3[-1] - 0.25 * spacing, spacing):
            k, t = arc_position(s3, s)
            marks.append(tick_across(pts[k], pts[k + 1], t, tick))
    return marks


def _sides(origin: np.ndarray, path: list[int]) -> list[list[int]]:
    """The two vertex chains (cut-mesh indices) along a dart: each path vertex's copies, tip shared."""
    copies = [np.flatnonzero(origin == p) for p in path]
    a = [int(c[0]) for c in copies[:-1]] + [int(copies[-1][0])]
    b = [int(c[-1]) for c in copies[:-1]] + [int(copies[-1][0])]
    return [a, b]
