"""CAM stage: DXF patterns to G-code toolpaths for a 2D cutter (knife, laser, plasma, router).

Public surface::

    from cellctl.cam import plan_job, CamOptions, CamResult, Tolerances, load_drawing
    result = plan_job("pattern.dxf", load_profile(None), CamOptions(kerf=0.2))
    result.gcode, result.stats, result.cuts

Everything below is pure (arrays and dataclasses); files are read only by
``dxf_import`` and written only by ``cellctl.commands.cam`` / ``preview`` helpers.
Lengths mm, feeds mm/min, angles rad, times s.
"""

from cellctl.cam.dxf_import import Drawing, load_drawing
from cellctl.cam.job import CamOptions, CamResult, plan_job
from cellctl.cam.tolerances import Tolerances

__all__ = ["plan_job", "CamOptions", "CamResult", "Tolerances", "load_drawing", "Drawing"]
