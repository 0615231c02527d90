"""``cellctl reconstruct FRAMES --camera camera.json -o MODEL/``: frames to a scaled 3D model of the dots.

Reads the frames of ``FRAMES`` (``plate.json`` beside them describes the base plate; without
one the default plate is assumed), detects the coded targets and dots of each frame, and
writes into ``MODEL/``: ``detections.json`` (as soon as detection is done, so it survives a
later failure), ``points.ply`` (base-plate frame, mm, with one-sigma precision), ``poses.json``
and ``report.json`` (Table 1 figures; compared with ``truth.json`` when the frames have one).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path

import numpy as np

from cellctl.errors import CaptureError, ConfigError
from cellctl.fsio import atomic_write_text
from cellctl.photogrammetry.camera_model import CameraModel, load_camera
from cellctl.photogrammetry.detect import DotParams, detect_markers, find_blobs, markers_mask
from cellctl.photogrammetry.matching import MatchSettings
from cellctl.photogrammetry.plate import BasePlate, default_plate, load_plate
from cellctl.photogrammetry.projection import INTRINSIC_NAMES
from cellctl.photogrammetry.reconstruct import ReconSettings, ViewDetections, reconstruct
from cellctl.photogrammetry.report import build_report, write_ply, write_report
from drivers.camera import IMAGE_EXTENSIONS, folder_frames

log = logging.getLogger(__name__)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reconstruct", help="reconstruct the projected dots in 3D (base-plate frame, mm)")
    p.add_argument("frames", help="folder of frames (with plate.json; truth.json is used for the report)")
    p.add_argument("--camera", required=True, metavar="camera.json", help="calibrated camera")
    p.add_argument("-o", "--output", required=True, metavar="MODEL", help="folder to write the model into")
    p.add_argument("--plate", metavar="plate.json", help="base plate description (default FRAMES/plate.json)")
    p.add_argument("--truth", metavar="truth.json", help="ground truth to compare with (default FRAMES/truth.json)")
    p.add_argument("--refine-intrinsics", default="", metavar="NAMES",
                   help=f"intrinsics to refine in the adjustment: 'all' or a comma list of {','.join(INTRINSIC_NAMES)}")
    p.add_argument("--min-views", type=int, default=3,
                   help="fewest oriented views, and views a dot must be matched in when below 3 (default 3)")
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                   help="processes detecting targets and dots (default: 2, or 1 on a one-core machine)")
    p.add_argument("--dot-radius", type=float, default=None, metavar="MM",
                   help="radius of the projected dots for the perspective correction of their centroids "
                        "(default: measured from the dots' image areas; 0: no correction)")
    p.set_defaults(func=run)


def _refine(text: str) -> tuple[str, ...]:
    if not text:
        return ()
    if text == "all":
        return ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in INTRINSIC_NAMES]
    if bad:
        raise ConfigError(f"--refine-intrinsics: unknown {', '.join(bad)} (use {', '.join(INTRINSIC_NAMES)} or all)")
    return names


def detect_frame(name: str, gray: np.ndarray, plate: BasePlate, cam: CameraModel | None = None,
                 params: DotParams = DotParams()) -> ViewDetections:
    """Coded targets and dots of one frame (px), with the dots' half-maximum areas (px^2); with
    ``cam``, target edges are fitted free of the lens."""
    markers = detect_markers(gray, plate, camera=cam)
    blobs = [b for b in find_blobs(gray, markers_mask(gray.shape, markers), params) if b.accepted]
    dots = np.array([(b.x, b.y) for b in blobs], float).reshape(-1, 2)
    log.info("%s: %d coded targets, %d dots", name, len(markers), len(dots))
    return ViewDetections(name, markers, dots, np.array([b.area for b in blobs], float))


def detect_all(folder: Path, cam: CameraModel, plate: BasePlate,
               jobs: int = 1) -> tuple[list[ViewDetections], dict[str, str], int]:
    """Detections of every usable frame (in name order); unusable frames with the reason; the
    count of image files. ``jobs`` > 1 detects in that many worker processes while this one reads."""
    files = sorted(p.name for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS)
    excluded: dict[str, str] = {}
    read = set()
    pool = ProcessPoolExecutor(max_workers=jobs) if jobs > 1 else None
    pending: list = []
    try:
        for frame in folder_frames(folder, grayscale=True):
            read.add(frame.name)
            if frame.size != cam.image_size:
                excluded[frame.name] = (f"{frame.name}: image is {frame.size[0]}x{frame.size[1]} px, the camera "
                                        f"{cam.image_size[0]}x{cam.image_size[1]} px (a frame of something else?)")
                log.warning("not using %s", excluded[frame.name])
                continue
            if pool is None:
                pending.append(detect_frame(frame.name, frame.gray, plate, cam))
            else:
                while sum(not f.done() for f in pending if isinstance(f, Future)) >= 2 * jobs:
                    wait([f for f in pending if isinstance(f, Future) and not f.done()], return_when=FIRST_COMPLETED)
                pending.append(pool.submit(detect_frame, frame.name, frame.gray, plate, cam))
        dets = [f.result() if isinstance(f, Future) else f for f in pending]
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    for name in files:
        if name not in read:
            excluded[name] = f"{name}: unreadable or corrupt image"
    return dets, excluded, len(files)


def _detections_json(dets: list[ViewDetections], excluded: dict[str, str]) -> dict:
    return {"units": "px", "frames": [{"frame": d.name, "markers": {str(k): v.tolist() for k, v in sorted(d.markers.items())},
                                       "dots": np.asarray(d.dots).tolist()} for d in dets],
            "excluded_frames": excluded}


def run(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    folder = Path(args.frames)
    if not folder.is_dir():
        raise CaptureError(f"{folder}: no such folder of frames")
    if args.min_views < 2:
        raise ConfigError("--min-views must be at least 2")
    if args.jobs < 1:
        raise ConfigError("--jobs must be at least 1")
    if args.dot_radius is not None and not (0 <= args.dot_radius < 100):
        raise ConfigError(f"--dot-radius {args.dot_radius}: give the dots' radius in mm (0 for no correction)")
    cam = load_camera(args.camera)
    plate_path = Path(args.plate) if args.plate else folder / "plate.json"
    if plate_path.is_file():
        plate = load_plate(plate_path)
    elif args.plate:
        raise CaptureError(f"{plate_path}: plate description not found")
    else:
        log.warning("%s: no plate.json; assuming the default base plate", folder)
        plate = default_plate()
    settings = ReconSettings(min_views=args.min_views, refine=_refine(args.refine_intrinsics),
                             match=MatchSettings(min_views=min(3, args.min_views)), dot_radius_mm=args.dot_radius)
    out = Path(args.output)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"{out}: cannot create the model folder ({err.strerror or err})") from err
    dets, excluded, n_files = detect_all(folder, cam, plate, args.jobs)
    if n_files == 0:
        raise CaptureError(f"{folder}: no image frames (JPEG, PNG or TIFF) in the folder")
    t_detect = time.perf_counter() - t0
    atomic_write_text(out / "detections.json", json.dumps(_detections_json(dets, excluded)) + "\n")
    try:
        model = reconstruct(dets, cam, plate, settings)
    except CaptureError as err:
        bad = [f for f in excluded.values()]
        raise type(err)(f"{err}{'; also ' + '; '.join(bad) if bad else ''} "
                        f"(detections kept in {out / 'detections.json'})") from err
    model.excluded = {**excluded, **model.excluded}
    model.stats["detect_s"] = t_detect
    truth_path = Path(args.truth) if args.truth else folder / "truth.json"
    truth = None
    if truth_path.is_file():
        try:
            truth = json.loads(truth_path.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise CaptureError(f"{truth_path}: unreadable truth ({err})") from err
    elif args.truth:
        raise CaptureError(f"{truth_path}: truth file not found")
    write_ply(out / "points.ply", model.points, model.sigma, model.n_views)
    poses = {"units": {"rvec": "rad", "tvec": "mm"}, "convention": "world (base plate) -> camera: x_cam = R x + t",
             "intrinsics": dict(zip(INTRINSIC_NAMES, model.intrinsics.tolist())),
             "views": [{"frame": p.name, "rvec": p.rvec.tolist(), "tvec": p.tvec.tolist()} for p in model.poses]}
    atomic_write_text(out / "poses.json", json.dumps(poses, indent=1) + "\n")
    model.stats["wall_s"] = time.perf_counter() - t0
    report = build_report(model, truth, n_files)
    write_report(out / "report.json", report)
    t1 = report["table1"]
    print(f"{len(model.points)} points from {len(model.poses)} of {n_files} frames -> {out}/points.ply "
          f"(RMS residual {report['rms_px']:.3f} px, 95 % precision X/Y/Z avg "
          f"{t1['Average'][0]:.4f}/{t1['Average'][1]:.4f}/{t1['Average'][2]:.4f} mm)")
    if "truth" in report and "error_mm" in report["truth"]:
        tr = report["truth"]
        print(f"vs truth: {tr['matched']} matched, {tr['unmatched_reconstructed']} unmatched, {tr['missing']} missing; "
              f"error mean {tr['error_mm']['mean_3d']:.4f} mm, max {tr['error_mm']['max_3d']:.4f} mm")
    for name, why in sorted(model.excluded.items()):
        print(f"not used: {why}")
    return 0
