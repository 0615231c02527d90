"""reconstruct: detect coded targets and dots in the frames (the job's detection parameters),
orient the views, bundle-adjust and triangulate (``cellctl.photogrammetry.reconstruct``); writes
points.ply, poses.json, detections.json and report.json (Table 1; against truth.json when the
frames came with one)."""

from __future__ import annotations

import json
from dataclasses import replace

from cellctl.errors import CaptureError
from cellctl.fsio import atomic_write_text


def run(ctx) -> dict:  # type: ignore[no-untyped-def]
    from cellctl.commands.reconstruct import _detections_json, _refine, detect_frame
    from cellctl.photogrammetry.camera_model import load_camera
    from cellctl.photogrammetry.detect import DotParams
    from cellctl.photogrammetry.matching import MatchSettings
    from cellctl.photogrammetry.plate import default_plate, load_plate
    from cellctl.photogrammetry.projection import INTRINSIC_NAMES
    from cellctl.photogrammetry.reconstruct import ReconSettings, reconstruct
    from cellctl.photogrammetry.report import build_report, write_ply, write_report
    from drivers.camera import folder_frames

    job, p = ctx.job, ctx.params
    folder = job.root / "frames"
    cam = load_camera(job.artefact("calibrate", "camera"))
    plate = load_plate(folder / "plate.json") if (folder / "plate.json").is_file() else default_plate()
    dot = replace(DotParams(), min_contrast=p["dot_min_contrast"], threshold=p["dot_threshold"] or None)
    used = [n for n in json.loads(job.artefact("import", "index").read_text())["frames"]]
    dets = []
    for k, frame in enumerate(f for f in folder_frames(folder, grayscale=True) if f.name in used):
        det = detect_frame(frame.name, frame.gray, plate, cam, dot)
        dets.append(det)
        ctx.progress(0.5 * (k + 1) / len(used), f"{frame.name}: {len(det.markers)} targets, {len(det.dots)} dots")
    atomic_write_text(ctx.output("detections"), json.dumps(_detections_json(dets, {})) + "\n")
    settings = ReconSettings(min_views=p["min_views"], refine=_refine(p["refine_intrinsics"]),
                             match=MatchSettings(min_views=min(3, p["min_views"])))
    model = reconstruct(dets, cam, plate, settings)
    if len(model.points) < p["min_points"]:
        raise CaptureError(f"only {len(model.points)} points reconstructed from {len(model.poses)} views "
                           f"(need {p['min_points']}, reconstruct.min_points); too few dots matched — check the "
                           "projector, the exposure and reconstruct.dot_min_contrast")
    truth_path = folder / "truth.json"
    truth = json.loads(truth_path.read_text()) if truth_path.is_file() else None
    write_ply(ctx.output("points"), model.points, model.sigma, model.n_views)
    poses = {"units": {"rvec": "rad", "tvec": "mm"}, "convention": "world (base plate) -> camera: x_cam = R x + t",
             "intrinsics": dict(zip(INTRINSIC_NAMES, model.intrinsics.tolist())),
             "views": [{"frame": v.name, "rvec": v.rvec.tolist(), "tvec": v.tvec.tolist()} for v in model.poses]}
    atomic_write_text(ctx.output("poses"), json.dumps(poses, indent=1) + "\n")
    report = build_report(model, truth, len(used))
    write_report(ctx.output("report"), report)
    t1 = report["table1"]
    fig = {"points": int(len(model.points)), "views": len(model.poses), "rms_px": report["rms_px"],
           "precision95_mm": [round(v, 4) for v in t1["Average"][:3]]}
    err = report.get("truth", {}).get("error_mm")
    if err:
        fig["truth_error_mean_mm"], fig["truth_error_max_mm"] = err["mean_3d"], err["max_3d"]
    if model.excluded:
        fig["views_not_used"] = len(model.excluded)
    return fig

