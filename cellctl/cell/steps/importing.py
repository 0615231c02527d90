"""import: every frame of the job decodes, has the checksum it was imported with, and all share
one resolution; writes import/frames.json (name, size px, sha256, EXIF focal length)."""

from __future__ import annotations

import json

import cv2
import numpy as np

from cellctl.cell.manifest import sha256_file
from cellctl.errors import CaptureError
from cellctl.fsio import atomic_write_text


def run(ctx) -> dict:  # type: ignore[no-untyped-def]
    job = ctx.job
    index = job._index()["views"]
    excluded = set(job.excluded())
    folder = job.root / "frames"
    if not index:
        raise CaptureError(f"{folder}: no image frames (JPEG, PNG or TIFF) in the job")
    used = [n for n in index if n not in excluded]
    if len(used) < ctx.params["min_frames"]:
        raise CaptureError(f"{folder}: {len(used)} frames left ({len(excluded)} excluded); need "
                           f"{ctx.params['min_frames']} (import.min_frames)")
    frames, sizes = {}, {}
    for k, name in enumerate(used):
        path = folder / name
        if not path.is_file():
            raise CaptureError(f"frames/{name}: missing from the job folder")
        if sha256_file(path) != index[name]["sha256"]:
            raise CaptureError(f"frames/{name}: changed since it was imported (checksum differs)")
        data = np.fromfile(path, dtype=np.uint8)
        img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
        if img is None or img.size == 0:
            raise CaptureError(f"frames/{name}: unreadable or corrupt image "
                               f"(leave it out: cellctl job exclude {job.root} {name})")
        size = (int(img.shape[1]), int(img.shape[0]))
        sizes.setdefault(size, []).append(name)
        frames[name] = {**index[name], "size": list(size)}
        ctx.progress((k + 1) / len(used), f"{name}: {size[0]}x{size[1]} px")
    if len(sizes) > 1:
        common = max(sizes, key=lambda s: len(sizes[s]))
        odd = next(n for s, names in sizes.items() if s != common for n in names)
        raise CaptureError(f"frames/{odd}: {frames[odd]['size'][0]}x{frames[odd]['size'][1]} px, the other frames "
                           f"{common[0]}x{common[1]} px (one camera setting per job; exclude it)")
    size = next(iter(sizes))
    atomic_write_text(ctx.output("index"), json.dumps({"frames": frames, "excluded": sorted(excluded),
                                                        "resolution": list(size)}, indent=1) + "\n")
    return {"frames": len(used), "excluded": len(excluded), "resolution": f"{size[0]}x{size[1]}"}
