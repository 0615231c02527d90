"""calibrate: the supplied camera.json checked against the frames' resolution, or a calibration
from the board frames in frames/calibration/ (``cellctl calibrate``)."""

from __future__ import annotations

import json
import shutil

from cellctl.cell.steps._cli import call
from cellctl.errors import CaptureError


def run(ctx) -> dict:  # type: ignore[no-untyped-def]
    from cellctl.photogrammetry.camera_model import load_camera

    job = ctx.job
    res = tuple(json.loads(job.artefact("import", "index").read_text())["resolution"])
    supplied = job.root / "camera.json"
    out = ctx.output("camera")
    if supplied.is_file():
        cam = load_camera(supplied)
        if tuple(cam.image_size) != res:
            raise CaptureError(f"{supplied}: calibrated for {cam.image_size[0]}x{cam.image_size[1]} px, the frames are "
                               f"{res[0]}x{res[1]} px (a calibration of another camera or setting)")
        shutil.copyfile(supplied, out)
        source = "supplied"
    else:
        folder = job.root / "frames" / "calibration"
        if not folder.is_dir():
            raise CaptureError(f"{folder}: no calibration frames and no camera.json "
                               "(give --camera-cal camera.json to `cellctl job new`)")
        p = ctx.params
        ctx.progress(0.1, f"calibrating from {folder}")
        call("calibrate", folder, "-o", out, "--min-views", p["min_views"], *([] if p["reject"] else ["--no-reject"]))
        cam = load_camera(out)
        if tuple(cam.image_size) != res:
            raise CaptureError(f"{folder}: board frames are {cam.image_size[0]}x{cam.image_size[1]} px, the views "
                               f"{res[0]}x{res[1]} px (calibrate at the capture setting)")
        source = "calibrated"
    data = json.loads(out.read_text())
    return {"source": source, "rms_px": data.get("rms_px"), "fx": round(cam.fx, 3), "fy": round(cam.fy, 3),
            "views_used": len(data.get("views_used", []) or [])}
