"""A surface developed into the pattern: points or a mesh -> fitted B-spline surface -> N x M grid ->
:func:`~cellctl.flatten.grid_mesh.flatten_grid`; the cut outline is the model's outline (the data's own
boundary, or the part's) mapped through the developed grid. Lengths mm.
"""

from __future__ import annotations

import numpy as np

from cellctl.flatten.bspline import fit_bspline
from cellctl.flatten.flattening import Flattening
from cellctl.flatten.grid_mesh import DEFAULT_CURVE_WEIGHT, flatten_grid
from cellctl.flatten.solve import SolveOptions
from cellctl.flatten.topology import check_disk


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
