"""Photogrammetry: base plate, camera model, target detection, calibration (capture) and bundle
adjustment, matching, triangulation (recon).

Public names are imported lazily so that loading one module (e.g. the bundle adjuster) does not
pull in every other one.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "BasePlate": "plate", "default_plate": "plate", "load_plate": "plate", "save_plate": "plate",
    "CameraModel": "camera_model", "load_camera": "camera_model", "save_camera": "camera_model",
    "detect_markers": "detect", "detect_dots": "detect", "markers_mask": "detect", "DotParams": "detect",
    "BoardSpec": "boards", "load_board": "boards", "save_board": "boards",
    "calibrate_views": "calibrate", "detect_board_views": "calibrate",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"cellctl.photogrammetry.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'cellctl.photogrammetry' has no attribute {name!r}")
