"""Frames from a folder of JPEG, PNG or TIFF files, in name order."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from cellctl.errors import CaptureError
from drivers.camera.frame import Frame

log = logging.getLogger(__name__)

IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".tif", ".tiff")


def exif_focal_mm(path: str | Path) -> float | None:
    """The EXIF FocalLength (mm) of an image file, or None (no EXIF, no tag, unreadable)."""
    try:
        from PIL import Image

        with Image.open(path) as im:
            exif = im.getexif()
            value = exif.get_ifd(0x8769).get(0x920A) or exif.get(0x920A)
    except Exception:  # noqa: BLE001 - EXIF is optional metadata; any failure means "none"
        return None
    try:
        return float(value) if value is not None and float(value) > 0 else None
    except (TypeError, ValueError, ZeroDivisionError):
        return None


def folder_frames(folder: str | Path, grayscale: bool = False) -> Iterator[Frame]:
    """Every readable image in ``folder`` (sorted by name); corrupt ones skipped with a warning."""
    root = Path(folder)
    if not root.is_dir():
        raise CaptureError(f"{root}: no such folder of frames")
    files = sorted(p for p in root.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS)
    flag = cv2.IMREAD_GRAYSCALE if grayscale else cv2.IMREAD_UNCHANGED
    for path in files:
        try:
            data = np.fromfile(path, dtype=np.uint8)
            image = cv2.imdecode(data, flag) if data.size else None
        except (OSError, cv2.error) as err:
            log.warning("skipping frame %s: %s", path, err)
            continue
        if image is None or image.size == 0:
            log.warning("skipping frame %s: unreadable or corrupt image", path)
            continue
        if image.ndim == 3 and image.shape[2] == 4 and not grayscale:
            image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
        yield Frame(path.name, image, exif_focal_mm(path), str(path))
