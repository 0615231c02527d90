"""``cellctl flatten``: a mesh, a points.ply or a MODEL/ folder -> pattern DXF (+ report, map, flat mesh).

Everything is computed in memory first; only then are the outputs written, each atomically, so a
failure leaves no half-written file and does not touch existing ones.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cellctl.commands._points import add_point_options
from cellctl.errors import ConfigError

if TYPE_CHECKING:
    from cellctl.flatten.flattening import Flattening

# the stage's modules (numpy, scipy, trimesh, ezdxf) are imported in the handler, not here: the CLI
# imports every command module to build its parser, and `cellctl profile` should not pay for them

#: the same as cellctl.flatten.grid_mesh.DEFAULT_ANGLE_WEIGHT / _CURVE_WEIGHT (a test keeps them equal);
#: the angle weight is automatic unless --angle-weight is given, this is the meshes' first weight
DEFAULT_ANGLE_WEIGHT = 0.05
DEFAULT_CURVE_WEIGHT = 0.0

DEFAULT_POINTS_GRID = (40, 40)


def parse_grid(text: str) -> tuple[int, int]:
    """``"40x40"`` -> (40, 40); ConfigError otherwise."""
    try:
        a, b = text.lower().split("x")
        n, m = int(a), int(b)
    except ValueError as err:
        raise ConfigError(f"--grid {text!r}: expected NxM, e.g. 40x40") from err
    if n < 3 or m < 3 or n * m > 1_000_000:
        raise ConfigError(f"--grid {text!r}: each side must be >= 3 and N*M <= 1e6")
    return n, m


def parse_percent(text: str) -> float:
    """``"2%"`` or ``"2"`` -> 0.02 (fraction)."""
    try:
        val = float(text.rstrip("%"))
    except ValueError as err:
        raise ConfigError(f"--stretch-limit {text!r}: expected a percentage such as 2%") from err
    if not 0 < val < 100:
        raise ConfigError(f"--stretch-limit {text!r}: must be between 0 and 100 %")
    return val / 100.0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("flatten", help="flatten a surface (mesh, points.ply, MODEL/ or SURFACE.json) into a DXF cutting pattern")
    p.add_argument("input", metavar="MESH_OR_MODEL", help="triangle mesh, points.ply, a MODEL/ folder, or the "
                   "SURFACE.json of `cellctl model --surface-out` (developed as fitted)")
    p.add_argument("-o", "--output", required=True, metavar="PATTERN.dxf", help="pattern DXF to write (mm)")
    p.add_argument("--grid", metavar="NxM", help="fit a B-spline surface and develop an NxM isoparametric grid "
                   "(default for point clouds: 40x40; meshes are flattened as they are without it)")
    p.add_argument("--report", metavar="FLATTEN.json", help="write the Table-2 style report")
    p.add_argument("--map", metavar="DISTORTION.png", help="write the distortion map")
    p.add_argument("--flat-mesh", metavar="FLAT.obj", help="write the flat mesh (same vertex order, z = 0)")
    p.add_argument("--stretch-limit", metavar="PCT", help="material stretch limit, e.g. 2%%: where the pattern "
                   "exceeds it, cut darts until it does not (default: the --machine profile's [material] "
                   "stretch_limit, if any)")
    p.add_argument("--max-darts", type=int, default=24, metavar="N",
                   help="most darts to cut for the stretch limit (default 24; 0 = only report where it is exceeded)")
    p.add_argument("--machine", metavar="PROFILE.toml", help="machine profile whose [material] gives the stretch limit")
    p.add_argument("--angle-weight", type=float, default=None,
                   help="weight of the angular term against the distance term (default: automatic per "
                        "surface, never worse than the start; the weights used are in the report)")
    p.add_argument("--curve-weight", type=float, default=DEFAULT_CURVE_WEIGHT,
                   help="grids: weight of each curve's turning-angle term (geodesic curvature, rad); "
                        f"default {DEFAULT_CURVE_WEIGHT} = off, e.g. 0.1 (about 1.5x the time)")
    p.add_argument("--distance-term", choices=("relative", "log"),
                   help="distance residual: (l-L)/L or log(l/L) (default: relative for grids, log for meshes)")
    p.add_argument("--max-iter", type=int, default=30, help="energy minimisation iterations (default 30)")
    p.add_argument("--tolerance", type=float, default=0.01, help="outline simplification tolerance, mm (0.01)")
    add_point_options(p)
    p.set_defaults(func=run)


def _check_outputs(args: argparse.Namespace) -> None:
    if Path(args.output).suffix.lower() != ".dxf":
        raise ConfigError(f"-o {args.output}: the pattern must be a .dxf file")
    for opt, suffix in (("report", ".json"), ("map", ".png"), ("flat_mesh", ".obj")):
        val = getattr(args, opt)
        if val and Path(val).suffix.lower() != suffix:
            raise ConfigError(f"--{opt.replace('_', '-')} {val}: expected a {suffix} file")
    if args.grid:
        parse_grid(args.grid)                     # refuse a bad option before any work is done
    if args.stretch_limit:
        parse_percent(args.stretch_limit)
    if args.max_darts < 0:
        raise ConfigError("--max-darts must be >= 0")
    stretch_limit(args)                           # the profile's [material] too, before any work
    if (args.angle_weight is not None and args.angle_weight < 0) or args.curve_weight < 0:
        raise ConfigError("--angle-weight and --curve-weight must be >= 0")
    if args.max_iter < 0:
        raise ConfigError("--max-iter must be >= 0")


def compute(args: argparse.Namespace) -> tuple["Flattening", dict[str, Any]]:
    """Load and flatten per the arguments; returns the flattening and the report dict."""
    from cellctl.flatten.grid_mesh import MESH_OPTIONS, flatten_mesh
    from cellctl.flatten.meshio import load_geometry
    from cellctl.flatten.solve import SolveOptions
    from cellctl.flatten.surface_pattern import flatten_surface
    from cellctl.commands._points import read_outline, select_points

    opts = SolveOptions(max_iter=args.max_iter)
    from cellctl.flatten.fitted import is_surface_file, load_surface

    if is_surface_file(args.input):              # the surface model of `cellctl model --surface-out`
        if args.outline:
            raise ConfigError(f"--outline: {args.input} is a fitted surface model; give the outline to `cellctl model`")
        from cellctl.flatten.surface_pattern import develop_surface

        fl = develop_surface(load_surface(args.input), parse_grid(args.grid) if args.grid else DEFAULT_POINTS_GRID,
                             args.angle_weight, opts, log_strain=args.distance_term == "log",
                             curve_weight=args.curve_weight)
        return _finish(args, fl, str(args.input), 0, 0)
    loaded = load_geometry(args.input)
    name = str(loaded.path)
    points, few_views, dropped, targets = select_points(loaded, args)
    if loaded.is_points or args.grid:
        shape = parse_grid(args.grid) if args.grid else DEFAULT_POINTS_GRID
        fl = flatten_surface(points, loaded.faces, shape, args.angle_weight, opts, name=name,
                             log_strain=args.distance_term == "log", curve_weight=args.curve_weight,
                             outline_xy=read_outline(args.outline) if args.outline else None,
                             edge_inset=args.edge_inset if targets else 0.0)
    else:
        opts = dataclasses.replace(MESH_OPTIONS, max_iter=args.max_iter)
        fl = flatten_mesh(loaded.vertices, loaded.faces, args.angle_weight, opts, name=name,
                          log_strain=(args.distance_term or "log") == "log")
    return _finish(args, fl, name, dropped, few_views)


def _finish(args: argparse.Namespace, fl: "Flattening", name: str, dropped: int,
            few_views: int) -> tuple["Flattening", dict[str, Any]]:
    """The report dict of a flattening, and the darts for the stretch limit."""
    from cellctl.flatten.flattening import summary
    from cellctl.flatten.metrics import DEFINITIONS
    from cellctl.flatten.stretch_limit import cuts_report, flatten_with_darts, stretch_report

    report = {
        "input": name,
        "kind": fl.kind,
        "start": fl.start,
        "grid": list(fl.grid_shape) if fl.grid_shape else None,
        "vertices": int(len(fl.vertices)), "faces": int(len(fl.faces)),
        "edges": int(len(fl.energy.edges)), "angles": int(len(fl.energy.triples)),
        "angle_weight": fl.weights.get("angle"),
        "weights": fl.weights,
        "curve_weight": args.curve_weight if fl.kind == "grid" else None,
        "distance_term": "log(l/L)" if fl.energy.log_strain else "(l-L)/L",
        "plate_points_dropped": dropped,
        "few_view_points_dropped": few_views,
        "definitions": DEFINITIONS,
        "iterations": [r.as_dict() for r in fl.solve.rows],
        "final": fl.solve.rows[-1].as_dict(),
        "rejected_steps": fl.solve.rejected_steps,
        "seconds": fl.seconds,
        **summary(fl),
        "surface_fit": fl.fit or None,
        "notes": fl.notes,
        "units": {"length": "mm", "area": "mm^2", "distortion": "%"},
    }
    limit = stretch_limit(args)
    if limit is not None:
        report["stretch"] = stretch_report(fl, limit)
        if report["stretch"]["exceeded"] and args.max_darts > 0:
            cut, record = flatten_with_darts(fl, limit, args.max_darts)
            report["darts"] = cuts_report(fl, cut, record, limit)
            report["stretch_after_darts"] = stretch_report(cut, limit)
            report["notes"] = report["notes"] + cut.notes
            fl = cut
    return fl, report


def stretch_limit(args: argparse.Namespace) -> float | None:
    """The stretch limit (fraction): --stretch-limit, else the --machine profile's [material] stretch_limit."""
    if args.stretch_limit:
        return parse_percent(args.stretch_limit)
    if args.machine:
        from cellctl.profile import load_profile

        prof = load_profile(args.machine)          # a bad [material] value is one line naming the profile
        if prof.material.stretch_limit:
            return prof.material.stretch_limit / 100.0
    return None


def run(args: argparse.Namespace) -> int:
    from cellctl.flatten.distortion_map import render_png
    from cellctl.flatten.flattening import summary
    from cellctl.flatten.meshio import write_flat_obj
    from cellctl.flatten.metrics import format_table
    from cellctl.flatten.pattern import Pattern, dxf_text
    from cellctl.fsio import atomic_write_bytes, atomic_write_text

    _check_outputs(args)
    fl, report = compute(args)
    pattern = Pattern(fl.outline, fl.cuts, fl.marks, fl.grain)
    dxf = dxf_text(pattern, args.tolerance)
    png = render_png(fl.vertices, fl.faces, fl.flat) if args.map else None
    atomic_write_text(args.output, dxf)
    if args.report:
        atomic_write_text(args.report, json.dumps(report, indent=2) + "\n")
    if png is not None:
        atomic_write_bytes(args.map, png)
    if args.flat_mesh:
        write_flat_obj(args.flat_mesh, fl.flat, fl.faces)
    print(format_table(fl.solve.rows))
    s = summary(fl)
    print(f"{fl.kind} ({fl.start}): {len(fl.vertices)} vertices, {len(fl.faces)} triangles, "
          f"{s['flipped_triangles']} flipped; pattern {s['size_mm'][0]:.1f} x {s['size_mm'][1]:.1f} mm, "
          f"area change {s['area_change_pct']:+.4f} %; {fl.seconds:.2f} s -> {args.output}")
    st = report.get("stretch_after_darts") or report.get("stretch")
    if "darts" in report:
        d = report["darts"]
        kind = "darts" if d["pieces"] == 1 else f"seams ({d['pieces']} pieces)"
        print(f"{kind}: {len(d['cuts'])} cut ({d['total_cut_length_mm']:.1f} mm in all); max distance deformation "
              f"{d['before']['dist_max_pct']:.3f} % -> {d['after']['dist_max_pct']:.3f} %")
    if st and st["exceeded"]:
        w = st["worst"][0]
        print(f"stretch limit {st['limit_pct']:g} % exceeded on {st['edges_over']} of {st['edges_total']} edges; "
              f"worst {w['strain_pct']:+.3f} % (by {w['excess_pct']:.3f} %) at 3D {w['at_3d_mm']} mm, "
              f"flat {w['at_flat_mm']} mm")
    elif st:
        print(f"stretch limit {st['limit_pct']:g} % respected (max {st['max_strain_pct']:.3f} %)")
    return 0
