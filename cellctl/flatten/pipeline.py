"""The flatten stage end to end over arrays: grid, mesh or points in, a :class:`Flattening` out.

* :func:`flatten_grid` - an isoparametric grid: strip development (the paper) + energy;
* :func:`flatten_mesh` - any disk-topology triangle mesh: LSCM (or Tutte) start + the same energy,
  with every triangle corner as the angular term;
* :func:`flatten_surface` - points or a mesh through a fitted B-spline surface sampled on an N x M
  grid; the cut outline is the data's own boundary mapped through the developed grid.
The layout is turned so the grain direction (u-curves, or the surface's first principal axis) is +x
and moved so its bounding box starts at (0, 0). Lengths mm.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from cellctl.flatten.bspline import drop_outliers, fit_bspline, fit_to_outline
from cellctl.flatten.develop import develop_grid
from cellctl.flatten.energy import Energy, signed_areas
from cellctl.flatten.freeboundary import free_boundary_start
from cellctl.flatten.grid import IsoGrid
from cellctl.flatten.solve import SolveOptions, SolveResult, grid_nested_dissection, minimise
from cellctl.flatten.surface import delaunay_mesh
from cellctl.flatten.topology import check_disk

DEFAULT_ANGLE_WEIGHT = 0.05
DEFAULT_CURVE_WEIGHT = 0.0   # 0.1 adds the geodesic-curvature term (about 1.5x the time)


@dataclass
class Flattening:
    """Result: 3D mesh (``vertices`` mm, ``faces``), its layout ``flat`` (n, 2) mm, the energy and
    solver record, and the pattern geometry (``outline``, ``marks``, ``grain``) in the same frame."""

    vertices: np.ndarray
    faces: np.ndarray
    flat: np.ndarray
    energy: Energy
    solve: SolveResult
    kind: str
    start: str
    outline: np.ndarray
    marks: list[np.ndarray] = field(default_factory=list)
    grain: tuple[np.ndarray, np.ndarray] | None = None
    grid_shape: tuple[int, int] | None = None
    seconds: float = 0.0
    notes: list[str] = field(default_factory=list)
    fit: dict = field(default_factory=dict)
    surface: object = None                  # the fitted B-spline surface (flatten_surface)
    outline_3d: np.ndarray | None = None    # the outline's points on that surface (k, 3) mm


def _orient(fl: Flattening, direction: np.ndarray) -> None:
    """Rotate ``direction`` (2,) onto +x and put the bounding-box corner at the origin, in place."""
    ang = float(np.arctan2(direction[1], direction[0]))
    c, s = np.cos(-ang), np.sin(-ang)
    rot = np.array([[c, -s], [s, c]])

    def tf(p: np.ndarray) -> np.ndarray:
        return np.asarray(p) @ rot.T

    flat = tf(fl.flat)
    outline = tf(fl.outline)
    lo = np.minimum(flat.min(0), outline.min(0))
    fl.flat = flat - lo
    fl.outline = outline - lo
    fl.marks = [tf(m) - lo for m in fl.marks]
    if fl.grain is not None:
        fl.grain = (tf(fl.grain[0]) - lo, tf(fl.grain[1]) - lo)
    fl.solve.x = fl.flat


def _grain_arrow(flat: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = flat.mean(0)
    ext = float((flat.max(0) - flat.min(0)).max())
    d = direction / np.linalg.norm(direction) * 0.1 * ext
    return c - d, c + d


def grid_boundary(shape: tuple[int, int]) -> np.ndarray:
    """Vertex indices around an ``n_u x n_v`` grid, counter-clockwise (u = +x, v = +y)."""
    nu, nv = shape
    idx = np.arange(nu * nv).reshape(nu, nv)
    return np.concatenate([idx[:-1, 0], idx[-1, :-1], idx[:0:-1, -1], idx[0, :0:-1]])


def flatten_grid(grid: IsoGrid, angle_weight: float = DEFAULT_ANGLE_WEIGHT,
                 options: SolveOptions = SolveOptions(), n_marks: int = 8, log_strain: bool = False,
                 curve_weight: float = DEFAULT_CURVE_WEIGHT) -> Flattening:
    """Develop an isoparametric grid strip by strip, then minimise the energy: distances, the angles
    between the u- and v-curves at every node, and (weight ``curve_weight``) each curve's turning
    angle at every node against its tangent-plane value (geodesic curvature)."""
    t0 = time.perf_counter()
    faces = grid.faces()
    normals = grid.normals()
    energy = Energy.build(grid.vertices, faces, grid.corner_angles(), w_angle=angle_weight, log_strain=log_strain,
                          turns=grid.curve_turns(), normals=normals.reshape(-1, 3), w_turn=curve_weight)
    x0 = develop_grid(grid, normals)
    res = minimise(energy, x0, options, grid_nested_dissection(*grid.shape, width=2 if curve_weight > 0 else 1))
    nu, nv = grid.shape
    x = res.x
    xg = x.reshape(nu, nv, 2)
    u_dir = (xg[1:] - xg[:-1]).reshape(-1, 2).sum(0)
    step_i = max(1, (nu - 1) // n_marks)
    step_j = max(1, (nv - 1) // n_marks)
    marks = [xg[:, j] for j in range(step_j, nv - 1, step_j)] + [xg[i, :] for i in range(step_i, nu - 1, step_i)]
    fl = Flattening(grid.vertices, faces, x, energy, res, "grid", "strip development", x[grid_boundary(grid.shape)],
                    marks, _grain_arrow(x, u_dir), grid.shape)
    _orient(fl, u_dir)
    fl.seconds = time.perf_counter() - t0
    return fl


def flatten_mesh(vertices: np.ndarray, faces: np.ndarray, angle_weight: float = DEFAULT_ANGLE_WEIGHT,
                 options: SolveOptions = SolveOptions(), name: str = "mesh", log_strain: bool = True) -> Flattening:
    """Flatten any disk-topology triangle mesh (vertices (n, 3) mm): free-boundary start + energy
    (by default with the log-strain distance term, see :class:`~cellctl.flatten.energy.Energy`)."""
    t0 = time.perf_counter()
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    boundary = check_disk(v, f, name)
    energy = Energy.build(v, f, w_angle=angle_weight, log_strain=log_strain)
    x0, start = free_boundary_start(v, f, boundary, energy.cost)
    res = minimise(energy, x0, options)
    x = res.x
    # grain: the surface's first principal axis, as laid flat (edge directions weighted by alignment)
    axis = np.linalg.svd(v - v.mean(0), full_matrices=False)[2][0]
    e = energy.edges
    d3 = (v[e[:, 1]] - v[e[:, 0]]) @ axis
    d2 = x[e[:, 1]] - x[e[:, 0]]
    direction = (d2 * d3[:, None]).sum(0)
    if not np.any(direction):
        direction = np.array([1.0, 0.0])
    fl = Flattening(v, f, x, energy, res, "mesh", start, x[boundary], [], _grain_arrow(x, direction))
    _orient(fl, direction)
    fl.seconds = time.perf_counter() - t0
    return fl


def _densify(loop: np.ndarray, step: float) -> np.ndarray:
    """Closed polygon (k, 2) mm with points added so no segment is longer than ``step`` mm."""
    out = []
    nxt = np.roll(loop, -1, axis=0)
    for a, b in zip(loop, nxt):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        t = np.arange(n)[:, None] / n
        out.append(a + t * (b - a))
    return np.vstack(out)


def _map_uv(points_uv: np.ndarray, u: np.ndarray, v: np.ndarray, flat_grid: np.ndarray) -> np.ndarray:
    """Map parameter points (k, 2) mm into the developed grid (n_u, n_v, 2) mm by bicubic interpolation
    of the grid's layout (bilinear cells would cut chords where the parametrisation stretches: ~0.1 mm
    on a 40x40 grid over a cylinder's steep sides)."""
    from scipy.interpolate import RectBivariateSpline

    pu = np.clip(points_uv[:, 0], u[0], u[-1])
    pv = np.clip(points_uv[:, 1], v[0], v[-1])
    k = min(3, len(u) - 1, len(v) - 1)
    return np.column_stack([RectBivariateSpline(u, v, flat_grid[..., c], kx=k, ky=k)(pu, pv, grid=False)
                            for c in range(2)])


def flatten_surface(points: np.ndarray, faces: np.ndarray | None, shape: tuple[int, int],
                    angle_weight: float = DEFAULT_ANGLE_WEIGHT, options: SolveOptions = SolveOptions(),
                    name: str = "points", log_strain: bool = False,
                    curve_weight: float = DEFAULT_CURVE_WEIGHT, outline_xy: np.ndarray | None = None) -> Flattening:
    """Points (faces None) or a mesh -> B-spline surface -> N x M grid -> :func:`flatten_grid`.

    The B-spline is fitted to the points (or mesh vertices) themselves - its least squares is the
    smoothing; the outline is the data's boundary (points: the Delaunay outline of the outer points)
    mapped into the developed grid. ``outline_xy`` (k, 2) mm: the part's outline in base-plate x, y
    (given by the operator); the surface is then continued from the outer points to it and it is the
    cut outline.
    """
    p = np.asarray(points, dtype=float)
    outliers = 0
    if faces is None:
        p, outliers = drop_outliers(p)      # measured points off the surface (dots cut by the rim)
        v, f, _ = delaunay_mesh(p)
    else:
        v, f = p, np.asarray(faces, dtype=np.int64)
    boundary = check_disk(v, f, name)
    reach: dict = {}
    if outline_xy is None:
        surf = fit_bspline(v)
        uv_outline = surf.frame.to_plane(v[boundary])[:, :2]
    else:
        surf, uv_outline = fit_to_outline(v, outline_xy)
        # how far the given outline lies beyond the measured points (there the surface is continued)
        import shapely

        data = shapely.Polygon(surf.frame.to_plane(v[boundary])[:, :2]).buffer(0)
        gap = np.where(shapely.contains_xy(data, uv_outline[:, 0], uv_outline[:, 1]), 0.0,
                       shapely.distance(shapely.points(uv_outline), data))
        reach = {"outline_beyond_data_max_mm": float(gap.max()), "outline_beyond_data_mean_mm": float(gap.mean())}
    grid, u, w = surf.sample_grid(*shape)
    fl = flatten_grid(grid, angle_weight, options, log_strain=log_strain, curve_weight=curve_weight)
    # the grid layout and fl.flat share one frame, so map the true boundary with fl.flat directly;
    # between the outer points the outline runs straight in the parameter plane, sampled at half a
    # grid cell so that its developed (curved) image is followed, not cut short by chords
    uv = _densify(uv_outline, 0.5 * min(u[1] - u[0], w[1] - w[0]))
    fl.outline = _map_uv(uv, u, w, fl.flat.reshape(shape[0], shape[1], 2))
    fl.surface = surf
    fl.outline_3d = surf.frame.from_plane(np.column_stack([uv, surf.height(uv[:, 0], uv[:, 1])]))
    fl.fit = {"rms_mm": surf.rms, "max_residual_mm": surf.max_residual, "n_coef": list(surf.coef.shape),
              "data_vertices": int(len(v)), "data_faces": int(len(f)), "outliers_dropped": outliers, **reach}
    fl.notes.append(("pattern outline = the data's boundary" if outline_xy is None else
                     "pattern outline = the given part outline") + " mapped through the developed grid; "
                    "distortion figures are over the whole grid rectangle")
    return fl


def stretch_report(fl: Flattening, limit: float, worst: int = 5) -> dict:
    """Edges whose |strain| exceeds ``limit`` (fraction, e.g. 0.02): count, worst, and where (mm)."""
    strain = fl.energy.distance_strain(fl.flat)
    over = np.flatnonzero(np.abs(strain) > limit)
    order = over[np.argsort(-np.abs(strain[over]))][:worst]
    e = fl.energy.edges
    where = [{"edge": [int(e[k, 0]), int(e[k, 1])], "strain_pct": float(strain[k] * 100),
              "excess_pct": float((abs(strain[k]) - limit) * 100),
              "at_3d_mm": ((fl.vertices[e[k, 0]] + fl.vertices[e[k, 1]]) / 2).round(3).tolist(),
              "at_flat_mm": ((fl.flat[e[k, 0]] + fl.flat[e[k, 1]]) / 2).round(3).tolist()} for k in order]
    return {"limit_pct": limit * 100, "edges_over": int(len(over)), "edges_total": int(len(strain)),
            "max_strain_pct": float(np.abs(strain).max() * 100), "exceeded": bool(len(over)), "worst": where}


def summary(fl: Flattening) -> dict:
    """Areas (mm^2), boundary lengths (mm) and fold count of the final layout."""
    v, f, x = fl.vertices, fl.faces, fl.flat
    a3 = float(0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum())
    a2 = float(signed_areas(x, f).sum())
    perim = float(np.linalg.norm(np.diff(np.vstack([fl.outline, fl.outline[:1]]), axis=0), axis=1).sum())
    return {"area_3d_mm2": a3, "area_flat_mm2": a2, "area_change_pct": (a2 - a3) / a3 * 100,
            "outline_length_mm": perim, "flipped_triangles": int(len(fl.energy.flipped(x))),
            "size_mm": (x.max(0) - x.min(0)).round(4).tolist()}
