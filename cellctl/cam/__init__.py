"""CAM stage: DXF patterns to G-code toolpaths for a 2D cutter (knife, laser, plasma, router).

Public surface::

    from cellctl.cam import plan_job, CamOptions, CamResult, Tolerances, load_drawing
    result = plan_job("pattern.dxf", load_profile(None), CamOptions(kerf=0.2))
    result.gcode, result.stats, result.cuts

Everything below is pure (arrays and dataclasses); files are read only by
``dxf_import`` and written only by ``cellctl.commands.cam``. Lengths mm, feeds
mm/min, angles rad, times s. The names are imported lazily so that ``cellctl``
commands that never plan a cut do not pay for ezdxf, shapely and scipy.
"""

from __future__ import annotations

import importlib
from typing import Any

POSTS = ("grbl", "linuxcnc")
PLACEMENTS = ("as-is", "lower-left", "center")

_LAZY = {
    "plan_job": "cellctl.cam.job", "CamOptions": "cellctl.cam.job", "CamResult": "cellctl.cam.job",
    "Tolerances": "cellctl.cam.tolerances", "load_drawing": "cellctl.cam.dxf_import",
    "Drawing": "cellctl.cam.dxf_import",
}

__all__ = ["plan_job", "CamOptions", "CamResult", "Tolerances", "load_drawing", "Drawing", "POSTS", "PLACEMENTS"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'cellctl.cam' has no attribute {name!r}")
