"""``cellctl model``: points.ply (or MODEL/) -> Delaunay surface mesh (smoothed), optionally a B-spline
isoparametric grid mesh; written as PLY/OBJ/STL."""

from __future__ import annotations

import argparse
import json

from cellctl.errors import ConfigError
from cellctl.flatten.bspline import fit_bspline
from cellctl.flatten.meshio import load_geometry, write_mesh
from cellctl.flatten.surface import delaunay_mesh, smooth_mesh
from cellctl.flatten.topology import check_disk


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
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cellctl.commands.flatten import parse_grid

    if bool(args.grid) != bool(args.grid_out):
        raise ConfigError("--grid and --grid-out go together")
    loaded = load_geometry(args.input)
    if not loaded.is_points:
        raise ConfigError(f"{loaded.path}: already a mesh; `cellctl model` builds one from points")
    v, f, _ = delaunay_mesh(loaded.vertices, args.max_edge_factor)
    v = smooth_mesh(v, f, args.smooth, args.smooth_iterations)
    check_disk(v, f, str(loaded.path))
    info = {"points": int(len(loaded.vertices)), "vertices": int(len(v)), "faces": int(len(f))}
    grid_mesh = None
    if args.grid:
        surf = fit_bspline(v)
        grid, _, _ = surf.sample_grid(*parse_grid(args.grid))
        grid_mesh = (grid.vertices, grid.faces())
        info.update(grid=list(grid.shape), fit_rms_mm=surf.rms, fit_max_residual_mm=surf.max_residual)
    write_mesh(args.output, v, f)
    if grid_mesh is not None:
        write_mesh(args.grid_out, *grid_mesh)
    print(json.dumps(info))
    return 0
