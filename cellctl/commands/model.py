"""``cellctl model``: points.ply (or MODEL/) -> Delaunay surface mesh (smoothed), optionally a B-spline
isoparametric grid mesh and the surface model itself (SURFACE.json, which ``cellctl flatten`` develops),
fitted to the measured points, not the smoothed ones; meshes written as PLY/OBJ/STL.
Points on the base plate (z below ``--min-height`` mm in the base-plate frame), and reconstructed points
seen in fewer than ``--min-views`` views (slivers of dots cut by the rim), are left out."""

from __future__ import annotations

import argparse
import json

from cellctl.commands._points import add_point_options
from cellctl.errors import ConfigError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("model", help="surface model from measured points: Delaunay mesh, smoothing, B-spline grid")
    p.add_argument("input", metavar="POINTS_OR_MODEL", help="points.ply or a MODEL/ folder")
    p.add_argument("-o", "--output", required=True, metavar="MESH.ply", help="surface mesh (.ply, .obj, .stl)")
    p.add_argument("--smooth", choices=("taubin", "laplacian", "none"), default="taubin")
    p.add_argument("--smooth-iterations", type=int, default=10)
    p.add_argument("--max-edge-factor", type=float, default=3.0,
                   help="outline: drop boundary triangles with an edge above this x the median edge (3)")
    p.add_argument("--grid", metavar="NxM", help="also sample a fitted B-spline surface on an NxM grid")
    p.add_argument("--grid-out", metavar="GRID.obj", help="where to write the grid mesh (with --grid)")
    p.add_argument("--surface-out", metavar="SURFACE.json",
                   help="write the fitted surface model (B-spline and outline): `cellctl flatten SURFACE.json` develops it")
    add_point_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cellctl.commands.flatten import parse_grid
    from cellctl.flatten.fitted import model_surface
    from cellctl.flatten.meshio import load_geometry, write_mesh
    from cellctl.flatten.surface import delaunay_mesh, smooth_mesh
    from cellctl.flatten.topology import check_disk

    if bool(args.grid) != bool(args.grid_out):
        raise ConfigError("--grid and --grid-out go together")
    if args.surface_out and not str(args.surface_out).lower().endswith(".json"):
        raise ConfigError(f"--surface-out {args.surface_out}: expected a .json file")
    from cellctl.commands._points import read_outline, select_points

    outline = read_outline(args.outline) if args.outline else None
    loaded = load_geometry(args.input)
    if not loaded.is_points:
        raise ConfigError(f"{loaded.path}: already a mesh; `cellctl model` builds one from points")
    points, few_views, dropped, targets = select_points(loaded, args)
    v, f, _ = delaunay_mesh(points, args.max_edge_factor)
    v = smooth_mesh(v, f, args.smooth, args.smooth_iterations)
    check_disk(v, f, str(loaded.path))
    info = {"points": int(len(loaded.vertices)), "few_view_points_dropped": few_views,
            "plate_points_dropped": dropped, "vertices": int(len(v)),
            "faces": int(len(f))}
    grid_mesh, model = None, None
    if args.grid or args.surface_out or outline is not None or targets:
        model = model_surface(points, outline, str(loaded.path),      # as `cellctl flatten` fits it
                              args.edge_inset if targets else 0.0)
        surf = model.surface
        info.update(fit_rms_mm=surf.rms, fit_max_residual_mm=surf.max_residual, n_coef=list(surf.coef.shape),
                    outliers_dropped=model.info["outliers_dropped"],
                    outline_source=model.info["outline_source"],
                    **{k: model.info[k] for k in ("outline_beyond_data_max_mm", "outline_beyond_data_mean_mm",
                                                  "continued_with", "edge_targets") if k in model.info})
    if args.grid:
        grid, _, _ = surf.sample_grid(*parse_grid(args.grid))
        grid_mesh = (grid.vertices, grid.faces())
        info["grid"] = list(grid.shape)
    write_mesh(args.output, v, f)
    if grid_mesh is not None:
        write_mesh(args.grid_out, *grid_mesh)
    if args.surface_out and model is not None:
        from cellctl.flatten.fitted import surface_json
        from cellctl.fsio import atomic_write_text

        atomic_write_text(args.surface_out, surface_json(model))
    print(json.dumps(info))
    return 0
