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

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from cellctl import progress
from cellctl.flatten.bspline import fit_bspline
from cellctl.flatten.darts import propose_darts, seam_marks, split_to_limit
from cellctl.flatten.develop import develop_grid
from cellctl.flatten.energy import Energy, signed_areas
from cellctl.flatten.freeboundary import free_boundary_start
from cellctl.flatten.grid import IsoGrid
from cellctl.flatten.metrics import distortion_row
from cellctl.flatten.solve import SolveOptions, SolveResult, grid_nested_dissection, minimise
from cellctl.flatten.topology import boundary_loops, check_disk

DEFAULT_ANGLE_WEIGHT = 0.05
DEFAULT_CURVE_WEIGHT = 0.0   # 0.1 adds the geodesic-curvature term (about 1.5x the time)
#: general meshes stop at a 0.3 % energy decrease per step: past it the 15-17k-vertex meshes gain
#: < 0.005 % of distance deformation per (second-long) step (bff_face 15.467 against 15.466 % at 0.1 %)
#: and give the lagged factor up after two failed CG attempts in a row (see LaggedSolver)
MESH_OPTIONS = SolveOptions(ftol=3e-3, cg_give_up=2)
#: darts are tried while the uncut pattern's maximum strain is at most this multiple of the stretch
#: limit (the 60 deg cap: 1.8x, 2-4 darts); beyond it the surface is split into pieces directly
DARTS_REACH = 5.0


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
    weights: dict = field(default_factory=dict)
    cuts: list[np.ndarray] = field(default_factory=list)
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


def normalised_angle_weight(energy: Energy, x0: np.ndarray) -> float:
    """``w_a = sqrt(sum r_d^2 / sum r_a^2)`` at ``x0``: the angle weight that gives both terms the same
    energy at the start (each term normalised by its start value)."""
    r = dataclasses.replace(energy, w_dist=1.0, w_angle=1.0, w_turn=0.0).residuals(x0)
    nd = len(energy.edges)
    sd, sa = float(np.dot(r[:nd], r[:nd])), float(np.dot(r[nd:], r[nd:]))
    return float(np.sqrt(sd / sa)) if sa > 0 and sd > 0 else DEFAULT_ANGLE_WEIGHT


def minimise_weighted(energy: Energy, x0: np.ndarray, angle_weight: float | None, options: SolveOptions,
                      ordering: np.ndarray | None = None, rule: str = "total",
                      first_weight: float | None = None) -> tuple[Energy, SolveResult, dict]:
    """Minimise ``energy`` from ``x0``. A number ``angle_weight`` is the operator's weight, used as it is.
    ``None`` (automatic): start from ``first_weight`` (default the normalised weight,
    :func:`normalised_angle_weight`) and let the solver raise it while the layout is worse than the
    start by ``rule`` (``"total"``: the Table-2 total; ``"both"``: either mean), see
    :class:`~cellctl.flatten.solve.SolveOptions`. Returns the energy with the final weight, the
    result and the weights record for the report."""
    if angle_weight is not None:
        e = dataclasses.replace(energy, w_angle=float(angle_weight))
        return e, minimise(e, x0, options, ordering), {"distance": 1.0, "angle": float(angle_weight),
                                                       "mode": "operator (--angle-weight)"}
    w_norm = normalised_angle_weight(energy, x0)
    w0 = w_norm if first_weight is None else first_weight
    e = dataclasses.replace(energy, w_angle=w0)
    res = minimise(e, x0, dataclasses.replace(options, never_worse=rule), ordering)
    text = {"total": "the Table-2 total", "both": "each of the mean distance and mean angle"}[rule]
    return dataclasses.replace(e, w_angle=res.angle_weight), res, {
        "distance": 1.0, "angle": res.angle_weight, "mode": "auto", "first": w0, "normalised": w_norm,
        "rule": (f"{text} at most the start's; the angle weight rises x1.5 per step while it is not "
                 "(x2.25, x3.4, ... while the steps stall)"),
        "raises": res.weight_raises, "reverted_to_last_good": res.reverted}


def flatten_grid(grid: IsoGrid, angle_weight: float | None = None,
                 options: SolveOptions = SolveOptions(), n_marks: int = 8, log_strain: bool = False,
                 curve_weight: float = DEFAULT_CURVE_WEIGHT) -> Flattening:
    """Develop an isoparametric grid strip by strip, then minimise the energy: distances, the angles
    between the u- and v-curves at every node, and (weight ``curve_weight``) each curve's turning
    angle at every node against its tangent-plane value (geodesic curvature)."""
    t0 = time.perf_counter()
    faces = grid.faces()
    normals = grid.normals()
    energy = Energy.build(grid.vertices, faces, grid.corner_angles(), log_strain=log_strain,
                          turns=grid.curve_turns(), normals=normals.reshape(-1, 3), w_turn=curve_weight)
    x0 = develop_grid(grid, normals)
    order = grid_nested_dissection(*grid.shape, width=2 if curve_weight > 0 else 1)
    energy, res, weights = minimise_weighted(energy, x0, angle_weight, options, order, rule="both")
    nu, nv = grid.shape
    x = res.x
    xg = x.reshape(nu, nv, 2)
    u_dir = (xg[1:] - xg[:-1]).reshape(-1, 2).sum(0)
    step_i = max(1, (nu - 1) // n_marks)
    step_j = max(1, (nv - 1) // n_marks)
    marks = [xg[:, j] for j in range(step_j, nv - 1, step_j)] + [xg[i, :] for i in range(step_i, nu - 1, step_i)]
    fl = Flattening(grid.vertices, faces, x, energy, res, "grid", "strip development", x[grid_boundary(grid.shape)],
                    marks, _grain_arrow(x, u_dir), grid.shape, weights=weights)
    _orient(fl, u_dir)
    fl.seconds = time.perf_counter() - t0
    return fl


def flatten_mesh(vertices: np.ndarray, faces: np.ndarray, angle_weight: float | None = None,
                 options: SolveOptions = MESH_OPTIONS, name: str = "mesh", log_strain: bool = True) -> Flattening:
    """Flatten any disk-topology triangle mesh (vertices (n, 3) mm): free-boundary start + energy
    (by default with the log-strain distance term, see :class:`~cellctl.flatten.energy.Energy`)."""
    t0 = time.perf_counter()
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    boundary = check_disk(v, f, name)
    energy = Energy.build(v, f, w_angle=DEFAULT_ANGLE_WEIGHT if angle_weight is None else angle_weight,
                          log_strain=log_strain)
    x0, start = free_boundary_start(v, f, boundary, energy.cost)
    energy, res, weights = minimise_weighted(energy, x0, angle_weight, options, first_weight=DEFAULT_ANGLE_WEIGHT)
    x = res.x
    # grain: the surface's first principal axis, as laid flat (edge directions weighted by alignment)
    axis = np.linalg.svd(v - v.mean(0), full_matrices=False)[2][0]
    e = energy.edges
    d3 = (v[e[:, 1]] - v[e[:, 0]]) @ axis
    d2 = x[e[:, 1]] - x[e[:, 0]]
    direction = (d2 * d3[:, None]).sum(0)
    if not np.any(direction):
        direction = np.array([1.0, 0.0])
    fl = Flattening(v, f, x, energy, res, "mesh", start, x[boundary], [], _grain_arrow(x, direction),
                    weights=weights)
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
                    angle_weight: float | None = None, options: SolveOptions = SolveOptions(),
                    name: str = "points", log_strain: bool = False,
                    curve_weight: float = DEFAULT_CURVE_WEIGHT, outline_xy: np.ndarray | None = None,
                    edge_inset: float = 0.0) -> Flattening:
    """Points (faces None) or a mesh -> B-spline surface -> N x M grid -> :func:`flatten_grid`.

    Points: the surface model of :func:`cellctl.flatten.fitted.model_surface` (the one ``cellctl
    model`` writes); a mesh: the B-spline fitted to its vertices, its boundary the outline.
    ``outline_xy`` (k, 2) mm (points only): the part's outline in base-plate x, y (given by the
    operator); the surface is then continued from the outer points to it and it is the cut outline.
    ``edge_inset`` mm (points only, no outline): the outer points are edge targets that far inside the
    rim; the outline is derived from them.
    """
    from cellctl.flatten.fitted import ModelSurface, model_surface

    p = np.asarray(points, dtype=float)
    if faces is None:
        model = model_surface(p, outline_xy, name, edge_inset)
    else:
        f = np.asarray(faces, dtype=np.int64)
        boundary = check_disk(p, f, name)
        surf = fit_bspline(p)
        uv = surf.frame.to_plane(p[boundary])[:, :2]
        model = ModelSurface(surf, uv, uv, {"rms_mm": surf.rms, "max_residual_mm": surf.max_residual,
                                            "n_coef": list(surf.coef.shape), "data_vertices": int(len(p)),
                                            "data_faces": int(len(f)), "outliers_dropped": 0})
    return develop_surface(model, shape, angle_weight, options, log_strain=log_strain, curve_weight=curve_weight)


def develop_surface(model, shape: tuple[int, int], angle_weight: float | None = None,  # type: ignore[no-untyped-def]
                    options: SolveOptions = SolveOptions(), log_strain: bool = False,
                    curve_weight: float = DEFAULT_CURVE_WEIGHT) -> Flattening:
    """A surface model (:class:`cellctl.flatten.fitted.ModelSurface`) sampled on an N x M grid and
    developed (:func:`flatten_grid`); its outline mapped through the developed grid is the pattern's."""
    surf = model.surface
    grid, u, w = surf.sample_grid(*shape)
    fl = flatten_grid(grid, angle_weight, options, log_strain=log_strain, curve_weight=curve_weight)
    # the grid layout and fl.flat share one frame, so map the true boundary with fl.flat directly;
    # between the outer points the outline runs straight in the parameter plane, sampled at half a
    # grid cell so that its developed (curved) image is followed, not cut short by chords
    uv = _densify(model.outline_uv, 0.5 * min(u[1] - u[0], w[1] - w[0]))
    fl.outline = _map_uv(uv, u, w, fl.flat.reshape(shape[0], shape[1], 2))
    fl.surface = surf
    fl.outline_3d = surf.frame.from_plane(np.column_stack([uv, surf.height(uv[:, 0], uv[:, 1])]))
    fl.fit = dict(model.info)
    fl.notes.append(("pattern outline = the part outline from the edge targets"
                     if model.info.get("outline_source") == "edge targets" else
                     "pattern outline = the given part outline" if model.outline_given else
                     "pattern outline = the data's boundary") + " mapped through the developed grid; "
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


def flatten_with_darts(fl: Flattening, limit: float, max_darts: int = 24, max_pieces: int = 32,
                       angle_weight: float | None = DEFAULT_ANGLE_WEIGHT) -> tuple[Flattening, dict]:
    """Cut ``fl``'s surface until no edge strains more than ``limit`` (fraction), see
    :mod:`cellctl.flatten.darts`: greedy darts from the boundary first (one piece); if they do not get
    there, seams that split it into pieces (recursive bisection), whichever is within the limit with
    the least cut length, else the lower maximum strain. Each cut mesh or piece is flattened as a
    general mesh (distance first: ``angle_weight`` 0.05 by default, the limit being on distance).
    Returns the flattening of the result - for pieces one mesh of all pieces laid side by side (its
    ``outline`` the first piece's, ``cuts`` the others'), marks the matching seam ticks plus the grain
    arrow - and the cut record for the report (:func:`cuts_report`)."""
    def lay(v: np.ndarray, f: np.ndarray) -> Flattening:
        with progress.silenced():          # trial layouts: their rows are not the pattern's Table 2
            return flatten_mesh(v, f, angle_weight)

    def strains(g: Flattening) -> tuple[np.ndarray, np.ndarray]:
        return g.energy.edges, g.energy.distance_strain(g.flat)

    first = lay(fl.vertices, fl.faces) if fl.kind != "mesh" else fl
    v0 = fl.vertices
    t0 = time.perf_counter()
    uncut = float(np.abs(strains(first)[1]).max())
    # darts relieve a few times the limit; far beyond it (a hemisphere: 23x) only seams will do
    darts = max_darts if uncut <= DARTS_REACH * limit else 0
    res = propose_darts(v0, fl.faces, limit, lay, strains, max_darts=darts, first=first)
    out: Flattening = res.flattening
    worst = float(np.abs(strains(out)[1]).max())
    record = {"method": "darts from the boundary (greedy, shortest first)", "pieces": 1,
              "cuts": [{"kind": "dart", "length_mm": d.length_mm, "mouth_3d_mm": v0[d.path[0]].round(3).tolist(),
                        "tip_3d_mm": v0[d.path[-1]].round(3).tolist(), "path_vertices": d.path} for d in res.darts],
              "history": res.history, "piece_max_strain_pct": [worst * 100]}
    if worst > limit:
        pcs = split_to_limit(v0, fl.faces, limit, lay, strains, max_pieces=max_pieces, first=first)
        if pcs.max_strain < worst:
            out = _lay_out_pieces(fl, pcs)
            record = {"method": "seams splitting the surface into pieces (recursive bisection)",
                      "pieces": len(pcs.faces),
                      "cuts": [{"kind": "seam", "length_mm": _path_length(v0, sm),
                                "from_3d_mm": v0[sm[0]].round(3).tolist(), "to_3d_mm": v0[sm[-1]].round(3).tolist(),
                                "path_vertices": sm} for sm in pcs.seams],
                      "history": res.history + pcs.history,
                      "piece_max_strain_pct": [float(np.abs(strains(g)[1]).max() * 100) for g in pcs.flattenings],
                      "piece_vertices": [vs.tolist() for vs in pcs.vertex_sets]}
    elif res.darts:
        ext = float(np.linalg.norm(out.flat.max(0) - out.flat.min(0)))
        for d in res.darts:
            out.marks += seam_marks(out.flat, res.vertices, res.origin, d, spacing=d.length_mm / 4, tick=0.01 * ext)
    if record["cuts"]:
        out.notes.append(f"{len(record['cuts'])} {record['cuts'][0]['kind']}(s) cut to keep every edge within the "
                         f"{limit * 100:g} % stretch limit ({record['pieces']} piece(s)); seam ticks on MARK")
    out.seconds = fl.seconds + time.perf_counter() - t0
    return out, record


def _path_length(v: np.ndarray, path: list[int]) -> float:
    return float(np.linalg.norm(np.diff(v[path], axis=0), axis=1).sum())


def _lay_out_pieces(fl: Flattening, pcs) -> Flattening:
    """All pieces in one flattening: side by side along +x (gap 5 % of the largest), ticks across
    every seam edge at the same 3D arc length on both pieces it borders."""
    v0 = fl.vertices
    verts, faces, flats, loops = [], [], [], []
    gap = 0.05 * max(float(np.ptp(g.flat, axis=0).max()) for g in pcs.flattenings)
    x_at, base = 0.0, 0
    where: dict[int, list[tuple[int, int]]] = {}          # uncut vertex -> (piece, global index)
    for k, (vs, pf, g) in enumerate(zip(pcs.vertex_sets, pcs.faces, pcs.flattenings)):
        q = g.flat - g.flat.min(0) + [x_at, 0.0]
        x_at = float(q[:, 0].max()) + gap
        verts.append(v0[vs])
        faces.append(pf + base)
        flats.append(q)
        loops.append(q[boundary_loops(pf)[0]])
        for j, u in enumerate(vs):
            where.setdefault(int(u), []).append((k, base + j))
        base += len(vs)
    v, f, x = np.vstack(verts), np.vstack(faces), np.vstack(flats)
    energy = Energy.build(v, f, w_angle=DEFAULT_ANGLE_WEIGHT, log_strain=True)
    piece_of = np.concatenate([np.full(len(vs), k) for k, vs in enumerate(pcs.vertex_sets)])
    edge_set = {tuple(e) for e in energy.edges.tolist()}
    marks = []
    tick = 0.01 * float(np.ptp(x, axis=0).max())
    for seam in pcs.seams:
        s3 = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(v0[seam], axis=0), axis=1))])
        for s in np.linspace(0.0, s3[-1], 6)[1:-1]:
            i = min(int(np.searchsorted(s3, s, side="right")) - 1, len(seam) - 2)
            t = (s - s3[i]) / max(s3[i + 1] - s3[i], 1e-12)
            for ka, ga in where[seam[i]]:
                for kb, gb in where[seam[i + 1]]:
                    if ka == kb and tuple(sorted((ga, gb))) in edge_set and piece_of[ga] == ka:
                        p, d = (1 - t) * x[ga] + t * x[gb], x[gb] - x[ga]
                        n = np.array([-d[1], d[0]]) / max(float(np.linalg.norm(d)), 1e-12)
                        marks.append(np.array([p - 0.5 * tick * n, p + 0.5 * tick * n]))
    res = SolveResult(x=x, rows=[distortion_row(energy, x, 0)])
    out = Flattening(v, f, x, energy, res, "pieces", f"{len(pcs.faces)} pieces", loops[0], marks,
                     _grain_arrow(flats[0], np.array([1.0, 0.0])), weights=fl.weights)
    out.cuts = loops[1:]
    return out


def cuts_report(before: Flattening, after: Flattening, record: dict, limit: float) -> dict:
    """The cuts and the distortion before and after them, for the report (mm, %)."""
    def figures(g: Flattening) -> dict:
        s = np.abs(g.energy.distance_strain(g.flat)) * 100
        return {"dist_mean_pct": float(s.mean()), "dist_max_pct": float(s.max()),
                "edges_over_limit": int((s > limit * 100).sum()), "vertices": int(len(g.vertices))}

    return {"limit_pct": limit * 100, **{k: v for k, v in record.items() if k not in ("history",)},
            "before": figures(before), "after": figures(after),
            "within_limit": bool(np.abs(after.energy.distance_strain(after.flat)).max() <= limit),
            "total_cut_length_mm": float(sum(c["length_mm"] for c in record["cuts"])),
            "history": record["history"]}
