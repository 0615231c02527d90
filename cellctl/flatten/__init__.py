"""Surface model and flattening: measured points or a mesh -> planar cutting pattern (DXF).

Method after Azariadis & Aspragathos (seed paper section 2.2): an isometric, geodesic-curvature
preserving development of one family of isoparametric curves, strip by strip from a reference curve
(:mod:`.develop`), then minimisation of an energy of distance deformation between nodes plus angular
distortion at nodes (:mod:`.energy`, :mod:`.solve`), reported as the paper's Table 2 (:mod:`.metrics`).
All lengths mm, angles rad.
"""

from cellctl.flatten.develop import develop_curve, develop_grid
from cellctl.flatten.energy import Energy
from cellctl.flatten.flattening import Flattening, summary
from cellctl.flatten.grid import IsoGrid
from cellctl.flatten.grid_mesh import flatten_grid, flatten_mesh
from cellctl.flatten.metrics import DEFINITIONS, DistortionRow, distortion_row, format_table
from cellctl.flatten.pattern import Pattern, dxf_text, write_dxf
from cellctl.flatten.solve import SolveOptions, SolveResult, minimise
from cellctl.flatten.stretch_limit import stretch_report
from cellctl.flatten.surface_pattern import flatten_surface
from cellctl.flatten.topology import check_disk

__all__ = [
    "DEFINITIONS",
    "DistortionRow",
    "Energy",
    "Flattening",
    "IsoGrid",
    "Pattern",
    "SolveOptions",
    "SolveResult",
    "check_disk",
    "develop_curve",
    "develop_grid",
    "distortion_row",
    "dxf_text",
    "flatten_grid",
    "flatten_mesh",
    "flatten_surface",
    "format_table",
    "minimise",
    "stretch_report",
    "summary",
    "write_dxf",
]
