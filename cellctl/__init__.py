"""cellctl: shop-floor controller for a capture-to-cut cell.

Stages (pure cores): ``cellctl.gcode``, ``cellctl.motion``, ``cellctl.cam``,
``cellctl.photogrammetry``, ``cellctl.flatten``; faces: ``cellctl.cli``, ``cellctl.tui``.
Device links live in the top-level ``drivers`` package, simulators in ``simulators``.
"""

from cellctl.errors import CellError

__version__ = "0.1.0"
__all__ = ["CellError", "__version__"]
