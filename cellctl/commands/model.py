"""``cellctl model``: points.ply (or MODEL/) -> Delaunay surface mesh (smoothed), optionally a B-spline
isoparametric grid mesh and the surface model itself (SURFACE.json, which ``cellctl flatten`` develops),
fitted to the measured points, not the smoothed ones; meshes written as PLY/OBJ/STL.
Points on the base plate (z below ``--min-height`` mm in the base-plate frame), and reconstructed points
seen in fewer than ``--min-views`` views (slivers of dots cut by the rim), are left out."""

from __future__ import annotations

import argparse
import json

from cellctl.errors import ConfigError, GeometryError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("model", help="surface model from measured points: Delaunay mesh, smoothing, B-spline grid")
    p.add_argument("input", metavar="POINTS_OR_MODEL", help="points.ply or a MODEL/ folder")
    p.add_argument("-o", "--output", required=True, metavar="MESH.ply", help="surface mesh (.ply, .obj, .stl)")
    p.add_argument("--smooth", choices=("taubin", "laplacian", "none"), default="taubin")
    p.add_argument("--smooth-iterations", type=int, default=10)
    p.add_argument("--max-edge-factor", type=float, default=3.0,
                   help="outline: drop boundary triangles with an edge above this x the median edge (3)")
    p.add_argument("--min-height", type=float, default=0.5, metavar="MM",
                   help="drop points below this z (base-plate frame, mm) as plate dots (0.5)")
    p.add_argument("--keep-plate", action="store_true", help="keep the points on the plate")
    p.add_argument("--min-views", type=int, default=None, metavar="N",
                   help="reconstructed points: leave out those seen in fewer than N views (default: half the views of the best-seen point, at least 5; 0 keeps all)")
    p.add_argument("--grid", metavar="NxM", help="also sample a fitted B-spline surface on an NxM grid")
    p.add_argument("--grid-out", metavar="GRID.obj", help="where to write the grid mesh (with --grid)")
    p.add_argument("--surface-out", metavar="SURFACE.json",
                   help="write the fitted surface model (B-spline and outline): `cellctl flatten SURFACE.json` develops it")
    p.add_argument("--edge-inset", type=float, default=0.0, metavar="MM",
                   help="point clouds: the outermost points are edge targets stuck MM inside the part's rim "
                        "(base-plate x, y); the part's outline is derived from them and they are kept "
                        "however few views saw them (default 0: no edge targets; --outline wins)")
    p.add_argument("--outline", metavar="OUTLINE.json",
                   help="the part's outline in base-plate x, y (mm; as `cellctl flatten --outline`): the "
                        "fitted surface is continued to it and it is the cut outline")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cellctl.commands.flatten import parse_grid
    from cellctl.flatten.fitted import model_surface
    from cellctl.flatten.meshio import load_geometry, write_mesh
    from cellctl.flatten.surface import (MIN_POINTS, delaunay_mesh, drop_few_view_points, drop_plate_points,
                                         rim_points, smooth_mesh)
    from cellctl.flatten.topology import check_disk

    if bool(args.grid) != bool(args.grid_out):
        raise ConfigError("--grid and --grid-out go together")
    if args.surface_out and not str(args.surface_out).lower().endswith(".json"):
        raise ConfigError(f"--surface-out {args.surface_out}: expected a .json file")
    from cellctl.commands.flatten import read_outline

    outline = read_outline(args.outline) if args.outline else None
    loaded = load_geometry(args.input)
    if not loaded.is_points:
        raise ConfigError(f"{loaded.path}: already a mesh; `cellctl model` builds one from points")
    if args.edge_inset < 0:
        raise ConfigError(f"--edge-inset {args.edge_inset}: give 0 (no edge targets) or the targets' inset, mm")
    targets = outline is None and args.edge_inset > 0
    exempt = rim_points(loaded.vertices, None if args.keep_plate else args.min_height) if targets else None
    points, few_views = drop_few_view_points(str(loaded.path), loaded.vertices,
                                             args.min_views, exempt)
    dropped = 0
    if not args.keep_plate:
        points, dropped = drop_plate_points(points, args.min_height)
        if dropped and len(points) < MIN_POINTS:
            raise GeometryError(f"{loaded.path}: only {len(points)} of {len(loaded.vertices)} points lie above "
                                f"z = {args.min_height:g} mm; the rest are taken as base-plate dots "
                                "(--keep-plate or --min-height to change that)")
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
                                                  "edge_targets") if k in model.info})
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
