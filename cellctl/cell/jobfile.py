"""The job folder: JOB/job.toml (source, machine, material, every stage's parameters with the
defaults written out), JOB/machine.toml (the profile, copied), JOB/camera.json (a supplied
calibration, copied), JOB/frames/ (the imported frames, byte copies so EXIF stays) and
JOB/frames.json (their sha256, size and EXIF focal length), JOB/outline.json (the part's outline in
base-plate x, y mm, when given: the model's surface is continued to it and it is the cut outline)."""

from __future__ import annotations

import datetime as _dt
import shutil
import tomllib
from pathlib import Path
from typing import Any

from cellctl.cell import params as P
from cellctl.cell.manifest import sha256_file
from cellctl.cell.tomlw import dumps
from cellctl.cell.types import STAGES
from cellctl.errors import CaptureError, CellError, ConfigError
from cellctl.fsio import atomic_write_text

JOB_TOML, MACHINE_TOML, CAMERA_JSON, FRAMES, FRAMES_JSON = "job.toml", "machine.toml", "camera.json", "frames", "frames.json"
OUTLINE_JSON = "outline.json"   # the part's outline (base-plate x, y mm), when the operator gives one
SIDECARS = ("plate.json", "truth.json", "board.json")   # capture descriptions kept beside the frames

COMMENTS = {
    "source": "where the frames came from",
    "machine": "the machine profile, copied into machine.toml",
    "material": "the sheet: kerf mm, stretch limit %, sheet size and front-left corner (work coordinates) mm",
    "frames": "frames left out of calibrate and reconstruct",
    **{f"stages.{s}": f"parameters of the {s} stage (defaults written out)" for s in STAGES},
}


def read_job_toml(root: Path) -> dict[str, Any]:
    path = root / JOB_TOML
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise CellError(f"{root}: not a cellctl job folder (no {JOB_TOML}; make one with `cellctl job new`)") from None
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise CellError(f"{path}: unreadable job file ({err})") from err


def write_job_toml(root: Path, data: dict[str, Any]) -> None:
    atomic_write_text(root / JOB_TOML, "# cellctl job: edit with `cellctl job set` or the TUI\n" + dumps(data, COMMENTS))


def default_document(profile, source: dict[str, Any]) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    """job.toml content for a new job: the profile's material, every parameter at its default."""
    mat = profile.material
    work = profile.work_envelope()
    sheet = mat.sheet or (round(work.x[1] - mat.sheet_origin[0], 3), round(work.y[1] - mat.sheet_origin[1], 3))
    material = {"kerf": mat.kerf if mat.kerf is not None else profile.cutter.kerf,
                "stretch_limit": mat.stretch_limit if mat.stretch_limit is not None else 0.0,
                "sheet_width": float(sheet[0]), "sheet_height": float(sheet[1]),
                "sheet_origin_x": mat.sheet_origin[0], "sheet_origin_y": mat.sheet_origin[1]}
    stages = {s: {sp.name: sp.default for sp in P.all_specs()[s] if sp.name not in P.MATERIAL} for s in STAGES}
    return {
        "job": {"version": 1, "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")},
        "source": source,
        "machine": {"profile": MACHINE_TOML, "name": profile.name, "controller": profile.controller,
                    "copied_from": profile.source},
        "material": material,
        "frames": {"excluded": []},
        "stages": stages,
    }


def index_frames(root: Path) -> dict[str, Any]:
    """frames.json content: every image under JOB/frames with its sha256, size and EXIF focal length."""
    from drivers.camera import IMAGE_EXTENSIONS, exif_focal_mm

    folder = root / FRAMES

    def entry(p: Path) -> dict[str, Any]:
        return {"sha256": sha256_file(p), "bytes": p.stat().st_size, "exif_focal_mm": exif_focal_mm(p)}

    views = {p.name: entry(p) for p in sorted(folder.iterdir()) if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS}
    cal = folder / "calibration"
    calib = {p.name: entry(p) for p in sorted(cal.iterdir())
             if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS} if cal.is_dir() else {}
    sidecars = {str(p.relative_to(folder)): sha256_file(p) for p in sorted(folder.rglob("*.json"))}
    return {"views": views, "calibration": calib, "sidecars": sidecars}


def copy_frames(src: Path, dst: Path) -> None:
    """Byte copies of the frames of ``src`` (and its calibration/ folder and capture sidecars)."""
    from drivers.camera import IMAGE_EXTENSIONS

    if not src.is_dir():
        raise CaptureError(f"{src}: no such folder of frames")
    dst.mkdir(parents=True, exist_ok=True)
    for sub in (src, src / "calibration"):
        if not sub.is_dir():
            continue
        out = dst / sub.relative_to(src)
        out.mkdir(parents=True, exist_ok=True)
        for p in sorted(sub.iterdir()):
            if p.is_file() and (p.suffix.lower() in IMAGE_EXTENSIONS or p.name in SIDECARS):
                shutil.copy2(p, out / p.name)


def now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def check_new_folder(root: Path) -> None:
    if (root / JOB_TOML).exists():
        raise ConfigError(f"{root}: already a job folder (choose another or remove it)")
    if root.exists() and any(root.iterdir()):
        raise ConfigError(f"{root}: folder exists and is not empty")
