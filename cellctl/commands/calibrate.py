"""``cellctl calibrate FRAMES -o camera.json``: camera calibration from board frames.

The board is described by ``board.json`` beside the frames (or in ``FRAMES/calibration/``),
and/or by ``--pattern --rows --cols --size [--marker-size --dictionary]``, which override it.
"""

from __future__ import annotations

import argparse
import logging
from dataclasses import replace
from pathlib import Path

from cellctl.errors import CaptureError, ConfigError
from cellctl.photogrammetry.boards import PATTERNS, BoardSpec, load_board
from cellctl.photogrammetry.calibrate import calibrate_views, detect_board_views, refine_circle_views
from cellctl.photogrammetry.camera_model import save_camera
from drivers.camera import load_frames

log = logging.getLogger(__name__)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="calibrate the camera from frames of a calibration board")
    p.add_argument("frames", help="folder of board frames (or a capture folder with calibration/ inside)")
    p.add_argument("-o", "--output", required=True, help="camera.json to write")
    p.add_argument("--pattern", choices=PATTERNS, help="board type (default: from board.json)")
    p.add_argument("--rows", type=int, help="ChArUco: squares down; chessboard: inner corners; circles: rows")
    p.add_argument("--cols", type=int, help="ChArUco: squares across; chessboard: inner corners; circles: per row")
    p.add_argument("--size", type=float, help="square side or circle spacing, mm")
    p.add_argument("--marker-size", type=float, help="ChArUco marker side or circle diameter, mm")
    p.add_argument("--dictionary", help="ChArUco ArUco dictionary (e.g. DICT_5X5_100)")
    p.add_argument("--min-views", type=int, default=4, help="fewest usable views (default 4)")
    p.add_argument("--no-reject", action="store_true", help="keep every view (plain OpenCV calibration)")
    p.add_argument("--no-refine", action="store_true",
                   help="circle grids: keep OpenCV's blob centres and ideal board (no rectified re-detection)")
    p.set_defaults(func=run)


def board_for(folder: Path, args: argparse.Namespace) -> BoardSpec:
    """The board: board.json beside the frames, overridden by the command-line options."""
    spec = load_board(folder / "board.json") if (folder / "board.json").is_file() else None
    if spec is None:
        missing = [n for n in ("pattern", "rows", "cols", "size") if getattr(args, n) is None]
        if missing:
            raise ConfigError(f"{folder}: no board.json; give --{' --'.join(missing)}")
        spec = BoardSpec(args.pattern, args.rows, args.cols, args.size, args.marker_size or 0.0,
                         args.dictionary or "DICT_5X5_100")
    overrides = {k: v for k, v in (("pattern", args.pattern), ("rows", args.rows), ("cols", args.cols),
                                   ("square_mm", args.size), ("marker_mm", args.marker_size),
                                   ("dictionary", args.dictionary)) if v is not None}
    return replace(spec, **overrides) if overrides else spec


def run(args: argparse.Namespace) -> int:
    folder = Path(args.frames)
    if folder.is_dir() and not (folder / "board.json").exists() and (folder / "calibration" / "board.json").exists():
        folder = folder / "calibration"
    spec = board_for(folder, args)
    frames = load_frames(folder, min_frames=args.min_views, grayscale=True)
    sizes = {f.size for f in frames}
    if len(sizes) > 1:
        raise CaptureError(f"{folder}: frames of different sizes {sorted(sizes)}; one camera setting per calibration")
    views, failed = detect_board_views([(f.name, f.image) for f in frames], spec)
    for name, why in failed.items():
        log.warning("calibration view %s not used: %s", name, why)
    if len(views) < args.min_views:
        detail = "; ".join(f"{n}: {w}" for n, w in list(failed.items())[:6])
        raise CaptureError(f"{folder}: only {len(views)} of {len(frames)} frames show the {spec.pattern} board "
                           f"(need {args.min_views}); {detail}")
    image_size = sizes.pop()
    result = calibrate_views(views, image_size, min_views=args.min_views, reject=not args.no_reject)
    for name, why in result.rejected.items():
        log.warning("calibration view %s rejected: %s", name, why)
    extra = {"board": spec.to_json(), "views_used": result.used, "views_rejected": result.rejected,
             "views_without_board": failed}
    if spec.pattern in ("circles", "acircles") and not args.no_refine:
        result, extra["refinement"] = refine_circle_views(result, views, {f.name: f.image for f in frames}, spec,
                                                          image_size)
        log.info("circle centres refined: rms %.4f px (OpenCV %.4f px)", result.camera.rms_px,
                 extra["refinement"]["opencv_rms_px"])
    save_camera(result.camera, args.output, extra=extra)
    cam = result.camera
    vs = f" (OpenCV {extra['refinement']['opencv_rms_px']:.4f} px)" if "refinement" in extra else ""
    print(f"calibrated {len(result.used)} views ({len(result.rejected)} rejected, {len(failed)} without board): "
          f"rms {cam.rms_px:.4f} px{vs}, fx {cam.fx:.2f} fy {cam.fy:.2f} cx {cam.cx:.2f} cy {cam.cy:.2f} -> {args.output}")
    return 0
