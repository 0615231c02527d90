"""``cellctl sim camera``: render a synthetic capture session with its truth."""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path

from cellctl.errors import ConfigError

log = logging.getLogger(__name__)


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"resolution {text!r} is not WxH, e.g. 3072x2048") from None
    if w < 64 or h < 64:
        raise argparse.ArgumentTypeError(f"resolution {text!r} is too small")
    return w, h


def register(sub: argparse._SubParsersAction) -> None:
    from simulators.camera.scenes import SCENES

    p = sub.add_parser("camera", help="render synthetic frames of the cell with known truth")
    p.add_argument("--scene", default="saddle", choices=sorted(SCENES), help="object on the plate (default saddle)")
    p.add_argument("--views", type=int, default=24, help="number of convergent views (default 24)")
    p.add_argument("--seed", type=int, default=0, help="random seed (poses, noise, blobs)")
    p.add_argument("--spurious", type=float, default=0.0, help="spurious blobs as a fraction of the dots, e.g. 0.1")
    p.add_argument("--resolution", type=_resolution, default=(3072, 2048), help="WxH px (default 3072x2048)")
    p.add_argument("--dot-pitch", type=float, help="projected dot grid pitch, mm (default: dense, 6 mm at "
                   "3072 px wide, coarser in proportion for smaller frames)")
    p.add_argument("--dot-radius", type=float, help="projected dot radius, mm (default: pitch / 4.6, at most 2.5)")
    p.add_argument("--calib-views", type=int, default=12, help="calibration board frames (0: none; default 12)")
    p.add_argument("--calib-pattern", default="charuco", choices=("charuco", "chessboard", "circles", "acircles"))
    p.add_argument("--format", dest="fmt", default="png", choices=("png", "jpg"))
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                   help="views rendered in parallel worker processes (default 2; the frames do not depend on it)")
    p.add_argument("--edge-inset", type=float, default=None, metavar="MM",
                   help="edge targets (the dots' radius) stuck along the part's rim, centres MM inside it in "
                        "base-plate x, y (default: 3, or the twice the dot radius if larger; 0: none)")
    p.add_argument("--edge-spacing", type=float, default=None, metavar="MM",
                   help="edge targets at most MM apart along the rim (default 10, or 1.25 x a coarser dot pitch)")
    p.add_argument("-o", "--output", required=True, help="folder to write frames, truth.json, plate.json into")
    p.add_argument("--overwrite", action="store_true", help="replace a capture already in the output folder")
    p.set_defaults(func=run)


def _clear_previous(out: Path, overwrite: bool) -> None:
    """Refuse to mix two captures in one folder; with ``overwrite`` remove the old one's frames."""
    old = [p for p in (out / "truth.json", *out.glob("view_*.*")) if p.is_file()] if out.is_dir() else []
    if not old:
        return
    if not overwrite:
        raise ConfigError(f"{out}: already holds a capture ({old[0].name}, {len(old)} files); "
                          "choose another folder or give --overwrite")
    for p in [*out.glob("view_*.*"), *(out / "calibration").glob("calib_*.*")]:
        p.unlink()


def run(args: argparse.Namespace) -> int:
    from simulators.camera.simulator import SimSettings, simulate

    if args.views < 1 or args.views > 500:
        raise ConfigError(f"--views {args.views}: give 1..500")
    if args.jobs < 1:
        raise ConfigError("--jobs must be at least 1")
    if not 0.0 <= args.spurious <= 1.0:
        raise ConfigError(f"--spurious {args.spurious}: give a fraction 0..1")
    from simulators.camera.simulator import dense_dot_grid

    pitch, radius = dense_dot_grid(args.resolution, args.dot_pitch)
    args.dot_pitch, args.dot_radius = pitch, args.dot_radius if args.dot_radius is not None else radius
    if args.dot_pitch <= 4 * args.dot_radius or args.dot_radius <= 0:
        raise ConfigError(f"--dot-pitch {args.dot_pitch} mm must exceed 4x --dot-radius {args.dot_radius} mm")
    from simulators.camera.simulator import edge_inset_for, edge_spacing_for

    if args.edge_inset is None:
        args.edge_inset = edge_inset_for(args.dot_radius)
    if args.edge_spacing is None:
        args.edge_spacing = edge_spacing_for(args.dot_pitch)
    if args.edge_inset < 0 or args.edge_spacing <= 2 * args.dot_radius + 1:
        raise ConfigError(f"--edge-inset {args.edge_inset} / --edge-spacing {args.edge_spacing} mm: give an inset "
                          f">= 0 and a spacing above 2x the dot radius + 1 mm")
    if 0 < args.edge_inset < edge_inset_for(args.dot_radius):
        log.warning("--edge-inset %g mm: the rim passes %.2g mm from the edge of the %g mm targets and cuts them "
                    "where they are seen steeply (many are then lost); give %g mm, twice their radius", args.edge_inset,
                    args.edge_inset - args.dot_radius, args.dot_radius, edge_inset_for(args.dot_radius))
    _clear_previous(Path(args.output), args.overwrite)
    settings = SimSettings(scene=args.scene, views=args.views, seed=args.seed, spurious=args.spurious,
                           resolution=args.resolution, dot_pitch=args.dot_pitch, dot_radius=args.dot_radius,
                           calib_views=args.calib_views, calib_pattern=args.calib_pattern, fmt=args.fmt,
                           jobs=args.jobs, edge_targets=args.edge_inset > 0,
                           edge_inset=args.edge_inset or None, edge_spacing=args.edge_spacing)
    truth = simulate(args.output, settings)
    rim = f", {len(truth['edge_targets']['ids'])} of them edge targets {args.edge_inset:g} mm inside the rim" \
        if truth["edge_targets"] else ""
    print(f"{args.views} views of {args.scene} ({len(truth['dots'])} dots{rim}) and {args.calib_views} calibration "
          f"frames -> {args.output} in {truth['render_time_s']:.1f} s")
    return 0
