"""``cellctl cam IN.dxf -o OUT.nc``: a DXF pattern to G-code for the machine profile.

Everything is planned in memory first; only a job that builds completely is
written, each file atomically (write beside, then rename), so a refused job never
leaves a half-written or stale-but-new output behind.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import logging
import time
from collections.abc import Iterator
from pathlib import Path

from cellctl.cam import PLACEMENTS, POSTS
from cellctl.errors import ConfigError, GcodeError
from cellctl.fsio import atomic_write_bytes, atomic_write_text
from cellctl.profile import CUTTER_MODES, load_profile

log = logging.getLogger("cellctl.cam")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("cam", help="DXF pattern to G-code toolpaths (knife, laser, plasma, router)",
                       description="Convert a DXF drawing into G-code for the machine profile. Lengths in mm.")
    p.add_argument("dxf", metavar="IN.dxf", help="DXF drawing (text or binary, any version; damaged files are recovered)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.nc", help="G-code file to write")
    p.add_argument("--machine", metavar="PROFILE.toml", help="machine profile (default: the built-in profile)")
    p.add_argument("--mode", choices=CUTTER_MODES, help="cutter mode (default: the profile's cutter.mode)")
    p.add_argument("--post", choices=POSTS, default="grbl", help="post-processor (default grbl)")
    p.add_argument("--kerf", type=float, metavar="MM", help="cut width; the path is offset by half (default: profile)")
    p.add_argument("--feed", type=float, metavar="MM_PER_MIN", help="cutting feed (default: profile)")
    p.add_argument("--units", metavar="UNIT", help="drawing units when the file says none or lies: mm, cm, m, in, ft ...")
    p.add_argument("--layout", metavar="NAME",
                   help="cut this paper-space layout (default: model space; when that is empty, the first "
                        "layout holding geometry)")
    p.add_argument("--layers", metavar="A,B", help="only these layers (comma separated, case-insensitive)")
    p.add_argument("--layer-op", metavar="LAYER=OP,...",
                   help="operation per layer: cut (default), mark (as drawn, no kerf, first) or ignore, "
                        "e.g. MARK=mark,DIM=ignore")
    p.add_argument("--lead", choices=("arc", "line", "none"), default="arc", help="lead-in/out shape (default arc)")
    p.add_argument("--lead-length", type=float, default=2.0, metavar="MM", help="lead radius/length (default 2)")
    p.add_argument("--tabs", type=int, default=0, metavar="N", help="tabs (bridges) per part outline (default 0)")
    p.add_argument("--tab-width", type=float, default=3.0, metavar="MM", help="tab width (default 3)")
    p.add_argument("--tab-height", type=float, default=0.5, metavar="MM", help="router: material left under a tab")
    p.add_argument("--tolerance", type=float, default=0.01, metavar="MM",
                   help="chord tolerance for splines/ellipses (biarcs) and previews (default 0.01)")
    p.add_argument("--gap", type=float, default=0.01, metavar="MM",
                   help="endpoints closer than this are joined when chaining contours (default 0.01)")
    p.add_argument("--cut-open", action="store_true", help="also cut open contours as drawn (no kerf, no leads)")
    p.add_argument("--place", choices=PLACEMENTS, default="as-is",
                   help="as-is: DXF coordinates are work coordinates (default); lower-left / center: move the "
                        "drawing into the work envelope")
    p.add_argument("--no-optimise", action="store_true", help="cut in drawing order from the first vertex")
    p.add_argument("--no-estimate", action="store_true",
                   help="skip the cut-time estimate (the shared planner simulation; slow on huge jobs)")
    p.add_argument("--preview", metavar="OUT.svg", help="write an SVG preview (and a PNG beside it)")
    p.add_argument("--png", metavar="OUT.png", help="write the PNG preview here (default: beside the SVG)")
    p.add_argument("--report", metavar="OUT.json", help="write statistics as JSON")
    p.set_defaults(func=run)


@contextlib.contextmanager
def _gc_paused() -> Iterator[None]:
    """No cyclic garbage collection while planning: the drawing is hundreds of thousands of objects
    that all live to the end, and collecting over and over costs more than reading the file."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def run(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    from cellctl.cam.estimate import estimate_seconds
    from cellctl.cam.job import CamOptions, plan_job
    from cellctl.cam.operations import parse_layer_ops
    from cellctl.cam.preview import render_png, render_svg
    from cellctl.cam.tolerances import Tolerances

    prof = load_profile(args.machine)
    try:
        tol = Tolerances(gap=args.gap, chord=args.tolerance)
    except ConfigError as err:
        raise ConfigError(f"{args.dxf}: {err}") from err
    layers = tuple(s.strip() for s in args.layers.split(",") if s.strip()) if args.layers else None
    opt = CamOptions(kerf=args.kerf, mode=args.mode, feed=args.feed, units=args.units, layers=layers,
                     lead=args.lead, lead_length=args.lead_length, tabs=args.tabs, tab_width=args.tab_width,
                     tab_height=args.tab_height, post=args.post, cut_open=args.cut_open, place=args.place,
                     optimise=not args.no_optimise, tol=tol, layer_ops=parse_layer_ops(args.layer_op),
                     layout=args.layout)
    with _gc_paused():
        result = plan_job(args.dxf, prof, opt)
        text = result.gcode
        # render everything before writing anything, then write each file atomically
        svg = render_svg(result.program, str(args.dxf)) if args.preview else None
        png = render_png(result.program) if (args.preview or args.png) else None
    stats, warnings = result.stats, result.warnings
    del result  # the drawing and toolpaths are not needed for the estimate: free them first
    est = None
    if not args.no_estimate:
        gc.collect()
        try:
            est = estimate_seconds(text, prof)
        except GcodeError as err:  # our own output: a bug, but say where
            raise GcodeError(f"{args.dxf}: cut-time estimate: the G-code did not re-read: {err}") from err
    stats["estimated_time_s"] = est
    stats["plan_seconds"] = time.perf_counter() - t0
    atomic_write_text(args.output, text)
    if svg is not None:
        atomic_write_text(args.preview, svg)
    if png is not None:
        atomic_write_bytes(args.png or str(Path(args.preview).with_suffix(".png")), png)
    if args.report:
        atomic_write_text(args.report, json.dumps(stats, indent=2, default=float) + "\n")
    # a quiet console: one line for what was repaired, one for the rest; -v lists every warning
    for w in warnings:
        log.info("%s", w)
    if stats["repair_summary"]:
        log.warning("%s: %s", args.dxf, stats["repair_summary"])
    other = [w for w in warnings if not w.startswith(("repair: ", "repaired: "))]
    if other:
        log.warning("%s: %s%s", args.dxf, other[0], f" (and {len(other) - 1} more warnings; -v or --report "
                    "lists them)" if len(other) > 1 else "")
    s = stats
    eta = f", est. {est:.1f} s" if est is not None else ""
    print(f"{args.output}: {s['parts']} parts, {s['holes']} holes, {s['cuts']} cuts, "
          f"cut {s['cut_length_mm']:.1f} mm, travel {s['travel_length_mm']:.1f} mm, {s['pierces']} pierces{eta}"
          + (f"; {len(warnings)} warnings" if warnings else "")
          + (f"; {s['space']}" if s["space"] != "model space" else "") + f"; {s['units_note']}")
    return 0
