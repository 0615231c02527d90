"""Matching projected dots across oriented views: epipolar candidates, multi-view consistency.

The dots carry no identity, so a dot is matched by geometry alone. For each not yet matched dot
of a view, the dots of a few partner views (well converged on the object) that lie near its
epipolar line are candidates; each candidate pair is triangulated and the point projected into
every view, and the hypothesis that lands on a dot in the most views wins. A track is kept
when at least ``min_views`` views agree; its dots are then taken, so each detection belongs to
at most one point. A spurious blob has no consistent partner in other views and is left over;
a dot seen in few views still forms a track as long as ``min_views`` views see it.

Inputs are per view: world->camera rotation (3, 3) and translation (3,) mm, detected dot
centroids (N, 2) px and their normalised undistorted coordinates (N, 2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from cellctl.photogrammetry.camera_model import CameraModel
from cellctl.photogrammetry.triangulate import triangulate_linear


@dataclass(frozen=True)
class MatchSettings:
    """tol_px: reprojection tolerance px for a dot to support a hypothesis; epi_px: epipolar
    band half-width px; min_views: views a track needs; partners: partner views tried per view;
    angle_deg: preferred convergence angle to a partner, and its allowed range."""

    tol_px: float = 2.0
    epi_px: float = 3.0
    min_views: int = 3
    partners: int = 4
    angle_deg: tuple[float, float, float] = (40.0, 12.0, 80.0)


@dataclass
class ViewDots:
    """One oriented view with its dots."""

    rmat: np.ndarray          # (3, 3) world -> camera
    tvec: np.ndarray          # (3,) mm
    uv: np.ndarray            # (N, 2) px
    xn: np.ndarray            # (N, 2) normalised undistorted

    @property
    def centre(self) -> np.ndarray:
        return -self.rmat.T @ self.tvec


@dataclass
class Tracks:
    """Matched dots: observation k is dot ``obs_dot[k]`` of view ``obs_view[k]`` of point ``obs_point[k]``."""

    obs_view: np.ndarray
    obs_dot: np.ndarray
    obs_point: np.ndarray
    points: np.ndarray        # (n_points, 3) mm, linear triangulation
    n_points: int


def _project(cam: CameraModel, rmats: np.ndarray, tvecs: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel positions (V, M, 2) of points x (M, 3) in views (rotations (V, 3, 3), translations (V, 3))
    and whether each lies in front of its view (V, M)."""
    pc = np.einsum("vij,mj->vmi", rmats, x) + tvecs[:, None, :]
    front = pc[..., 2] > 1e-6
    z = np.where(front, pc[..., 2], 1.0)
    x_, y_ = pc[..., 0] / z, pc[..., 1] / z
    k1, k2, p1, p2, k3 = cam.dist
    r2 = x_ * x_ + y_ * y_
    rad = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x_ * rad + 2 * p1 * x_ * y_ + p2 * (r2 + 2 * x_ * x_)
    yd = y_ * rad + p1 * (r2 + 2 * y_ * y_) + 2 * p2 * x_ * y_
    return np.stack([cam.fx * xd + cam.cx, cam.fy * yd + cam.cy], axis=-1), front


def _partners(views: list[ViewDots], i: int, target: np.ndarray, s: MatchSettings) -> list[int]:
    pref, lo, hi = (np.radians(a) for a in s.angle_deg)
    di = views[i].centre - target
    di /= np.linalg.norm(di)
    scored = []
    for j, v in enumerate(views):
        if j == i or len(v.uv) == 0:
            continue
        dj = v.centre - target
        dj /= np.linalg.norm(dj)
        ang = float(np.arccos(np.clip(di @ dj, -1.0, 1.0)))
        if lo <= ang <= hi:
            scored.append((abs(ang - pref), j))
    return [j for _, j in sorted(scored)[: s.partners]]


@dataclass
class _Network:
    """The views' rotations (V, 3, 3) and translations (V, 3), and one k-d tree over all their dots:
    view k's dots shifted by k * ``SHIFT`` px in u, so one query finds each projection's nearest dot in
    its own view (another view's dots are always farther than any tolerance)."""

    rmats: np.ndarray
    tvecs: np.ndarray
    start: np.ndarray          # (V + 1,) first index of each view's dots in the tree
    tree: cKDTree
    shift: float

    @classmethod
    def build(cls, views: list[ViewDots], width: int) -> "_Network":
        shift = 4.0 * (width + 1000.0)
        start = np.concatenate([[0], np.cumsum([len(v.uv) for v in views])]).astype(np.intp)
        pts = [v.uv.reshape(-1, 2) + [k * shift, 0.0] for k, v in enumerate(views)]
        allp = np.concatenate(pts) if len(pts) else np.zeros((0, 2))
        return cls(np.array([v.rmat for v in views]), np.array([v.tvec for v in views]), start,
                   cKDTree(allp if len(allp) else np.zeros((0, 2))), shift)


def _support(cam: CameraModel, net: _Network, free: np.ndarray, x: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """For hypotheses x (M, 3): (hits (M, V) dot index or -1, sum of squared distances (M,)); ``free``
    (all views' dots, flat as in ``net``) says which dots may still be taken."""
    nv = len(net.rmats)
    hits = np.full((len(x), nv), -1, dtype=np.intp)
    ssd = np.zeros(len(x))
    uv_all, front_all = _project(cam, net.rmats, net.tvecs, x)
    w, h = cam.image_size
    ok_all = front_all & (uv_all[..., 0] > -tol) & (uv_all[..., 0] < w + tol) & (uv_all[..., 1] > -tol) \
        & (uv_all[..., 1] < h + tol)
    ok_all &= (net.start[1:] > net.start[:-1])[:, None]           # views with dots
    k, m = np.nonzero(ok_all)
    if not len(k) or net.tree.n == 0:
        return hits, ssd
    q = uv_all[k, m] + np.stack([k * net.shift, np.zeros(len(k))], axis=1)
    d, idx = net.tree.query(q, distance_upper_bound=tol)
    got = np.isfinite(d)
    k, m, d, idx = k[got], m[got], d[got], idx[got]
    fr = free[idx]
    k, m, d, idx = k[fr], m[fr], d[fr], idx[fr]
    hits[m, k] = idx - net.start[k]
    np.add.at(ssd, m, d ** 2)
    return hits, ssd


def _triangulate_hits(xn_all: np.ndarray, net: _Network, hits: np.ndarray) -> np.ndarray:
    """Linear triangulation of each row of ``hits`` (M, V) over its views (``xn_all``: all views' normalised dots, flat)."""
    m, nv = hits.shape
    pt, vw = np.nonzero(hits >= 0)
    xn = xn_all[net.start[vw] + hits[pt, vw]].reshape(-1, 2)
    return triangulate_linear(net.rmats, net.tvecs, xn, vw, pt, m)


def match_dots(views: list[ViewDots], cam: CameraModel, target: np.ndarray | None = None,
               settings: MatchSettings = MatchSettings()) -> Tracks:
    """Tracks of dots seen consistently in at least ``settings.min_views`` views.

    target: a point (mm) the views converge on, for choosing partner views (default: the
    point closest to all optical axes).
    """
    s = settings
    if target is None:
        target = _convergence_point(views)
    net = _Network.build(views, cam.image_size[0])
    flat_free = np.ones(int(net.start[-1]), bool)
    free = [flat_free[net.start[k]:net.start[k + 1]] for k in range(len(views))]   # views into flat_free
    xn_all = np.concatenate([v.xn.reshape(-1, 2) for v in views]) if views else np.zeros((0, 2))
    obs_v: list[int] = []
    obs_d: list[int] = []
    obs_p: list[int] = []
    pts: list[np.ndarray] = []
    f = cam.fx
    for i, vi in enumerate(views):
        for j in _partners(views, i, target, s):
            ui = np.flatnonzero(free[i])
            uj = np.flatnonzero(free[j])
            if len(ui) == 0 or len(uj) == 0:
                continue
            vj = views[j]
            r_ij = vj.rmat @ vi.rmat.T
            t_ij = vj.tvec - r_ij @ vi.tvec
            tx = np.array([[0, -t_ij[2], t_ij[1]], [t_ij[2], 0, -t_ij[0]], [-t_ij[1], t_ij[0], 0]])
            e = tx @ r_ij
            hi_ = np.column_stack([vi.xn[ui], np.ones(len(ui))])
            hj = np.column_stack([vj.xn[uj], np.ones(len(uj))])
            lines = hi_ @ e.T                                   # epipolar lines in view j
            dist = np.abs(lines @ hj.T) / np.linalg.norm(lines[:, :2], axis=1, keepdims=True) * f
            a, b = np.nonzero(dist < s.epi_px)
            if len(a) == 0:
                continue
            pair_hits = np.full((len(a), len(views)), -1, dtype=np.intp)
            pair_hits[:, i] = ui[a]
            pair_hits[:, j] = uj[b]
            x = _triangulate_hits(xn_all, net, pair_hits)
            good = np.all(np.isfinite(x), axis=1)
            hits, ssd = _support(cam, net, flat_free, np.where(good[:, None], x, 0.0), s.tol_px)
            hits[~good] = -1
            count = (hits >= 0).sum(axis=1)
            # the hypothesis must explain its own pair
            count[(hits[:, i] != ui[a]) | (hits[:, j] != uj[b])] = 0
            order = np.lexsort((ssd, -count))
            for h in order.tolist():
                if count[h] < s.min_views:
                    break
                row = hits[h]
                vs = np.flatnonzero(row >= 0)
                if not flat_free[net.start[vs] + row[vs]].all():
                    continue
                # re-triangulate on all views and gather once more with the better point
                x1 = _triangulate_hits(xn_all, net, row[None, :])
                if not np.all(np.isfinite(x1)):
                    continue
                row2, _ = _support(cam, net, flat_free, x1, s.tol_px)
                row2 = row2[0]
                if (row2 >= 0).sum() < s.min_views or row2[i] != row[i]:
                    continue
                p = len(pts)
                for v in np.flatnonzero(row2 >= 0).tolist():
                    free[v][row2[v]] = False
                    obs_v.append(v)
                    obs_d.append(int(row2[v]))
                    obs_p.append(p)
                # the same dots as the first gathering: the same point (most tracks)
                pts.append(x1[0] if np.array_equal(row2, row) else _triangulate_hits(xn_all, net, row2[None, :])[0])
    points = np.array(pts).reshape(-1, 3)
    return Tracks(np.array(obs_v, dtype=np.intp), np.array(obs_d, dtype=np.intp), np.array(obs_p, dtype=np.intp),
                  points, len(points))


def _convergence_point(views: list[ViewDots]) -> np.ndarray:
    """Least-squares point closest to all optical axes, mm."""
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for v in views:
        d = v.rmat[2]                      # optical axis in world coordinates
        p = np.eye(3) - np.outer(d, d)
        a += p
        b += p @ v.centre
    return np.linalg.lstsq(a, b, rcond=None)[0]
