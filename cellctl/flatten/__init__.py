"""Surface model and flattening: measured points or a mesh -> planar cutting pattern (DXF).

Method after Azariadis & Aspragathos (seed paper section 2.2): an isometric, geodesic-curvature
preserving development of one family of isoparametric curves, strip by strip from a reference curve
(:mod:`.develop`), then minimisation of an energy of distance deformation between nodes plus angular
distortion at nodes (:mod:`.energy`, :mod:`.solve`), reported as the paper's Table 2 (:mod:`.metrics`).
All lengths mm, angles rad.
"""

from cellctl.flatten.develop import develop_curve, develop_grid
from cellctl.flatten.energy import Energy
from cellctl.flatten.grid import IsoGrid
from cellctl.flatten.metrics import DEFINITIONS, DistortionRow, distortion_row, format_table
from cellctl.flatten.solve import SolveOptions, SolveResult, minimise

__all__ = [
    "DEFINITIONS",
    "DistortionRow",
    "Energy",
    "IsoGrid",
    "SolveOptions",
    "SolveResult",
    "develop_curve",
    "develop_grid",
    "distortion_row",
    "format_table",
    "minimise",
]
