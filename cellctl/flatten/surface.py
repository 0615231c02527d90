"""Surface model from measured points: parameter plane, Delaunay mesh, smoothing.

The parameter plane is the points' principal (PCA) plane; the points are triangulated there with
:class:`scipy.spatial.Delaunay`; the boundary comes from the outer points by peeling, from the outside
in, triangles whose boundary edge is longer than ``max_edge_factor`` times the median edge (so a
non-convex outline is followed);
then the mesh is smoothed (trimesh Taubin or Laplacian). Lengths mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import Delaunay, QhullError

from cellctl.errors import GeometryError

MIN_POINTS = 16


@dataclass(frozen=True)
class PlaneFrame:
    """Origin (3,) mm and orthonormal axes (3, 3) (rows: u, v, normal) of the parameter plane."""

    origin: np.ndarray
    axes: np.ndarray

    def to_plane(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) mm -> (n, 3) mm: (u, v, height above the plane)."""
        return (np.asarray(points, dtype=float) - self.origin) @ self.axes.T

    def from_plane(self, uvh: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`to_plane`."""
        return np.asarray(uvh, dtype=float) @ self.axes + self.origin


def drop_plate_points(points: np.ndarray, min_height: float) -> tuple[np.ndarray, int]:
    """Points (n, 3) mm in the base-plate frame (z = 0 on the plate, z up) without those lying on the
    plate (``z < min_height`` mm): the reconstruction measures the plate's dots too. Returns
    (kept points, number dropped)."""
    p = np.asarray(points, dtype=float)
    keep = p[:, 2] >= min_height
    return p[keep], int((~keep).sum())


def pca_frame(points: np.ndarray) -> PlaneFrame:
    """Principal plane of ``points`` (n, 3) mm; right-handed axes."""
    p = np.asarray(points, dtype=float)
    if len(p) < MIN_POINTS:
        raise GeometryError(f"too few points to model a surface: {len(p)} (need at least {MIN_POINTS})")
    c = p.mean(0)
    _, s, vt = np.linalg.svd(p - c, full_matrices=False)
    if s[1] <= 1e-9 * max(s[0], 1e-300):
        raise GeometryError("points are collinear: no surface to model")
    axes = vt.copy()
    axes[2] = np.cross(axes[0], axes[1])
    return PlaneFrame(c, axes)


def aligned_frame(points: np.ndarray) -> PlaneFrame:
    """PCA plane with its in-plane axes turned to the minimum-area rectangle around the points'
    footprint (so an isoparametric grid over that rectangle hugs the data); u along the long side."""
    import shapely

    frame = pca_frame(points)
    uv = frame.to_plane(points)[:, :2]
    rect = np.asarray(shapely.minimum_rotated_rectangle(shapely.MultiPoint(uv)).exterior.coords)[:4]
    sides = np.diff(np.vstack([rect, rect[:1]]), axis=0)
    long_side = sides[int(np.argmax(np.linalg.norm(sides, axis=1)))]
    ang = float(np.arctan2(long_side[1], long_side[0]))
    c, s_ = np.cos(ang), np.sin(ang)
    u_axis = c * frame.axes[0] + s_ * frame.axes[1]
    v_axis = np.cross(frame.axes[2], u_axis)
    return PlaneFrame(frame.origin, np.stack([u_axis, v_axis, frame.axes[2]]))


def delaunay_mesh(points: np.ndarray, max_edge_factor: float = 3.0) -> tuple[np.ndarray, np.ndarray, PlaneFrame]:
    """Triangulate ``points`` (n, 3) mm over their PCA plane; returns (vertices, faces, frame).

    Vertices not used by the kept triangles are dropped (the returned vertices are a subset, in order).
    """
    frame = pca_frame(points)
    p = np.asarray(points, dtype=float)
    uv = frame.to_plane(p)[:, :2]
    try:
        tri = Delaunay(uv)
    except QhullError as err:
        raise GeometryError(f"Delaunay triangulation of {len(p)} points failed ({str(err).splitlines()[0]})") from err
    f = tri.simplices.astype(np.int64)
    f = _peel_boundary(f, uv, max_edge_factor)
    n = len(p)
    # counter-clockwise in (u, v): normals along the plane normal
    a = uv[f]
    area = (a[:, 1, 0] - a[:, 0, 0]) * (a[:, 2, 1] - a[:, 0, 1]) - (a[:, 1, 1] - a[:, 0, 1]) * (a[:, 2, 0] - a[:, 0, 0])
    f[area < 0] = f[area < 0][:, [0, 2, 1]]
    keepv = np.zeros(n, bool)
    keepv[f.ravel()] = True
    remap = -np.ones(n, np.int64)
    remap[keepv] = np.arange(int(keepv.sum()))
    return p[keepv], remap[f], frame


#: a boundary triangle whose angle opposite the boundary edge exceeds this (rad) is a hull sliver
SLIVER_ANGLE = np.radians(160.0)


def _peel_boundary(f: np.ndarray, uv: np.ndarray, max_edge_factor: float) -> np.ndarray:
    """Drop, from the outside in, triangles whose boundary edge is longer than the threshold, so the
    outline follows the outer points instead of their convex hull, and hull slivers (a boundary edge
    bridging points that are nearly in line, e.g. a noisy straight row of dots); no interior holes
    are made."""
    el = np.stack([np.linalg.norm(uv[f[:, a]] - uv[f[:, b]], axis=1) for a, b in ((0, 1), (1, 2), (2, 0))], 1)
    limit = max_edge_factor * float(np.median(el))
    # angle opposite each edge (0,1) -> corner 2, (1,2) -> corner 0, (2,0) -> corner 1
    opp = np.empty_like(el)
    for k, (a, b, c) in enumerate(((2, 0, 1), (0, 1, 2), (1, 2, 0))):
        d1 = uv[f[:, b]] - uv[f[:, a]]
        d2 = uv[f[:, c]] - uv[f[:, a]]
        opp[:, k] = np.arctan2(np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]), np.einsum("ij,ij->i", d1, d2))
    bad_edge = (el > limit) | (opp > SLIVER_ANGLE)
    alive = np.ones(len(f), bool)
    while True:
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        key = np.sort(e, axis=1)
        code = key[:, 0] * (len(uv) + 1) + key[:, 1]
        live = np.tile(alive, 3)
        uniq, inv, cnt = np.unique(code[live], return_inverse=True, return_counts=True)
        on_boundary = np.zeros(len(code), bool)
        on_boundary[np.flatnonzero(live)] = cnt[inv] == 1
        long_b = (on_boundary & bad_edge.T.ravel()).reshape(3, -1).any(0)
        if not long_b.any():
            break
        alive &= ~long_b
    if not alive.any():
        raise GeometryError("no triangles left after trimming the Delaunay boundary (points too sparse?)")
    return f[alive]


def smooth_mesh(vertices: np.ndarray, faces: np.ndarray, method: str = "taubin", iterations: int = 10,
                lamb: float = 0.5, nu: float = 0.53, keep_outline: bool = True) -> np.ndarray:
    """Smoothed vertex positions (n, 3) mm; ``method`` 'taubin', 'laplacian' or 'none'.

    With ``keep_outline`` the boundary vertices move only along their surface normal, so the
    outline (the cut line later) does not shrink in the surface's plane.
    """
    if method == "none" or iterations <= 0:
        return np.asarray(vertices, dtype=float).copy()
    original = np.asarray(vertices, dtype=float)
    mesh = trimesh.Trimesh(vertices=original.copy(), faces=faces, process=False)
    normals = np.asarray(mesh.vertex_normals, dtype=float)
    if method == "taubin":
        trimesh.smoothing.filter_taubin(mesh, lamb=lamb, nu=nu, iterations=iterations)
    elif method == "laplacian":
        trimesh.smoothing.filter_laplacian(mesh, lamb=lamb, iterations=iterations)
    else:
        raise GeometryError(f"unknown smoothing method {method!r} (use taubin, laplacian or none)")
    out = np.asarray(mesh.vertices, dtype=float).copy()
    if keep_outline:
        from cellctl.flatten.topology import boundary_edges

        b = np.unique(boundary_edges(np.asarray(faces)))
        d = out[b] - original[b]
        out[b] = original[b] + np.einsum("ij,ij->i", d, normals[b])[:, None] * normals[b]
    return out


#: a reconstructed dot seen in fewer views is left out of the surface model by default: on a dense
#: grid the only such points are slivers of dots cut by the part's rim, seen at grazing angles,
#: which measure a point up to 0.3 mm off the surface (and dots few views agree on)
MIN_POINT_VIEWS = 5
#: ... and by default a dot seen in fewer than this fraction of the views of the best-seen dot (about
#: the capture's view count): the dots along the rim that only a few oblique views see come out up to
#: 0.07-0.11 mm inside the surface (24 views of the synthetic cylinder), those seen in half the views
#: within 0.03 mm, so the model's surface keeps within 0.05 mm of the part
FEW_VIEW_FRACTION = 0.5


def few_view_limit(n_views: np.ndarray) -> int:
    """The default fewest views (see :data:`FEW_VIEW_FRACTION`) for a cloud whose points were seen in
    ``n_views`` views each."""
    top = int(np.max(n_views)) if len(n_views) else 0
    return max(MIN_POINT_VIEWS, int(np.ceil(FEW_VIEW_FRACTION * top)))


#: the edge-target row's outline: boundary triangles are peeled only when an edge exceeds this x the
#: median edge (not 3x), so that a run of targets the reconstruction missed is bridged by a chord
#: along the row instead of exposing the projected dots inside it
EDGE_ROW_EDGE_FACTOR = 10.0


#: a point of the outermost row whose two row neighbours both lie further than this x the row's median
#: spacing is a stray (a mismatched or plate point beyond the rim), not an edge target
EDGE_ROW_STRAY_FACTOR = 3.0


def edge_row(points: np.ndarray, max_edge_factor: float = EDGE_ROW_EDGE_FACTOR, rounds: int = 8) -> np.ndarray:
    """Indices into ``points`` (n, 3) mm of their outermost row, in order around it: the boundary loop
    of their Delaunay mesh (:func:`delaunay_mesh`), strays left out (see :data:`EDGE_ROW_STRAY_FACTOR`;
    the row is taken again without them)."""
    from cellctl.flatten.topology import check_disk

    p = np.asarray(points, dtype=float)
    idx = np.arange(len(p))
    loop = idx[:0]
    for _ in range(rounds):
        v, f, _ = delaunay_mesh(p[idx], max_edge_factor)
        pos = {tuple(q): i for i, q in zip(idx, p[idx].tolist())}   # vertices keep their order: map back
        loop = np.array([pos[tuple(q)] for q in v[check_disk(v, f, "edge targets")].tolist()])
        e = np.linalg.norm(np.diff(p[np.append(loop, loop[0]), :2], axis=0), axis=1)   # edge k: loop k -> k+1
        far = e > EDGE_ROW_STRAY_FACTOR * float(np.median(e))
        stray = far & np.roll(far, 1)
        if not stray.any() or len(idx) - stray.sum() < MIN_POINTS:
            break
        idx = np.setdiff1d(idx, loop[stray])
    return loop


#: an edge target whose height stands off the smooth run of its row neighbours by more than this (mm)
#: is mis-measured (a blob merged with something behind the rim): left out of the model
EDGE_ROW_Z_TOL = 0.15


#: a row point is judged only where the row runs evenly about it: each of the four spacings between it
#: and its two neighbours on each side at most this x the row's median spacing. Across a missed target
#: the quadratic spans twice as far and misses a steep, curved profile by more than the tolerance
#: (a true 15 mm row on the half-resolution cylinder: 0.27 mm), and dropping that point widens the gap
#: for the next: the whole run was peeled off one after the other
EDGE_ROW_GAP_FACTOR = 1.5


def row_height_deviation(row: np.ndarray, turn_deg: float = 20.0,
                         max_gap_factor: float = EDGE_ROW_GAP_FACTOR) -> np.ndarray:
    """Per point of a closed row ``row`` (m, 3) mm (in order): how far (mm) its z stands off the
    quadratic (in arc length along the row, x, y) through its two neighbours on each side; NaN where
    the row turns by more than ``turn_deg`` (corners, not judged), where a spacing among those five
    points exceeds ``max_gap_factor`` x the row's median spacing (a missed neighbour: not judged), or
    for rows of fewer than 8 points."""
    m = len(row)
    out = np.full(m, np.nan)
    if m < 8:
        return out
    step = np.linalg.norm(np.diff(np.vstack([row[:, :2], row[:1, :2]]), axis=0), axis=1)   # k -> k+1
    longest = max_gap_factor * float(np.median(step))
    for i in range(m):
        k = [(i + d) % m for d in (-2, -1, 0, 1, 2)]
        if step[k[:4]].max() > longest:
            continue
        a, b = row[k[1], :2] - row[k[0], :2], row[k[4], :2] - row[k[3], :2]
        cos = a @ b / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-12)
        if np.degrees(np.arccos(np.clip(cos, -1, 1))) > turn_deg:
            continue
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(row[k, :2], axis=0), axis=1))])
        c = np.polyfit(np.delete(s, 2), row[[k[0], k[1], k[3], k[4]], 2], 2)
        out[i] = abs(np.polyval(c, s[2]) - row[i, 2])
    return out


def rim_points(points: np.ndarray, min_height: float | None = 0.5,
               max_edge_factor: float = EDGE_ROW_EDGE_FACTOR) -> np.ndarray:
    """Bool mask (n,) of the outermost row of ``points`` (n, 3) mm (:func:`edge_row`) among those at
    or above ``min_height`` mm (None: all) - the edge-target row when the part's rim carries one."""
    p = np.asarray(points, dtype=float)
    idx = np.arange(len(p)) if min_height is None else np.nonzero(p[:, 2] >= min_height)[0]
    out = np.zeros(len(p), bool)
    if len(idx) < MIN_POINTS:
        return out
    out[idx[edge_row(p[idx], max_edge_factor)]] = True
    return out


def drop_few_view_points(path: str, points: np.ndarray, min_views: int | None = None,
                         exempt: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """``points`` (n, 3) mm read from ``path`` without those its ``n_views`` property (a reconstruction's
    points.ply) counts below ``min_views`` (None: :func:`few_view_limit`; 0 keeps all); unchanged when
    the file has no such property. ``exempt`` (n,) bool: points kept however few views saw them (the
    edge targets, :func:`rim_points`)."""
    from pathlib import Path

    p = Path(path)
    if (min_views is not None and min_views <= 0) or p.suffix.lower() != ".ply":
        return points, 0
    try:
        with open(p, encoding="utf-8") as fh:
            head = [next(fh) for _ in range(40)]
    except (OSError, UnicodeDecodeError, StopIteration):
        return points, 0
    if not any(ln.strip() == "property int n_views" or ln.split()[-1:] == ["n_views"] for ln in head
               if ln.startswith("property")):
        return points, 0
    from cellctl.photogrammetry.report import read_ply_points

    _, cols = read_ply_points(p)
    views = cols["n_views"]
    if len(views) != len(points):
        return points, 0
    keep = views >= (few_view_limit(views) if min_views is None else min_views)
    if exempt is not None:
        keep |= np.asarray(exempt, bool)
    return np.asarray(points)[keep], int((~keep).sum())
