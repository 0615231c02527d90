"""Flattening an isoparametric grid or a triangle mesh over arrays: a start, then the energy minimised.

* :func:`flatten_grid` - an isoparametric grid: strip development (the paper) + energy;
* :func:`flatten_mesh` - any disk-topology triangle mesh: LSCM (or Tutte) start + the same energy,
  with every triangle corner as the angular term.

Both weigh the angle term the same way (:func:`minimise_weighted`). The layout is turned so the grain
direction (u-curves, or the surface's first principal axis) is +x and moved so its bounding box starts
at (0, 0). Lengths mm.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from cellctl.flatten.develop import develop_grid
from cellctl.flatten.energy import Energy
from cellctl.flatten.flattening import Flattening, grain_arrow, orient
from cellctl.flatten.freeboundary import free_boundary_start
from cellctl.flatten.grid import IsoGrid
from cellctl.flatten.solve import SolveOptions, SolveResult, grid_nested_dissection, minimise
from cellctl.flatten.topology import check_disk

DEFAULT_ANGLE_WEIGHT = 0.05
DEFAULT_CURVE_WEIGHT = 0.0   # 0.1 adds the geodesic-curvature term (about 1.5x the time)
#: general meshes stop at a 0.3 % energy decrease per step: past it the 15-17k-vertex meshes gain
#: < 0.005 % of distance deformation per (second-long) step (bff_face 15.467 against 15.466 % at 0.1 %)
#: and give the lagged factor up after two failed CG attempts in a row (see LaggedSolver)
MESH_OPTIONS = SolveOptions(ftol=3e-3, cg_give_up=2)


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
                    marks, grain_arrow(x, u_dir), grid.shape, weights=weights)
    orient(fl, u_dir)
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
    fl = Flattening(v, f, x, energy, res, "mesh", start, x[boundary], [], grain_arrow(x, direction),
                    weights=weights)
    orient(fl, direction)
    fl.seconds = time.perf_counter() - t0
    return fl
