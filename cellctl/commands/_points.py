"""The measured points a surface is fitted to, as ``cellctl model`` and ``cellctl flatten`` both choose
them: their shared options (plate height, few-view filter, edge targets, the operator's outline) and
the selection itself. Lengths mm (base-plate frame)."""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cellctl.errors import ConfigError, GeometryError

if TYPE_CHECKING:
    import numpy as np

log = logging.getLogger("cellctl.points")


def add_point_options(p: argparse.ArgumentParser) -> None:
    """``--min-height --keep-plate --min-views --edge-inset --outline`` (they apply to point clouds)."""
    p.add_argument("--min-height", type=float, default=0.5, metavar="MM",
                   help="point clouds: drop points below this z (base-plate frame, mm) as plate dots (0.5)")
    p.add_argument("--keep-plate", action="store_true", help="point clouds: keep the points on the plate")
    p.add_argument("--min-views", type=int, default=None, metavar="N",
                   help="reconstructed points: leave out those seen in fewer than N views (default: half the "
                        "views of the best-seen point, at least 5; 0 keeps all)")
    p.add_argument("--edge-inset", type=float, default=0.0, metavar="MM",
                   help="point clouds: the outermost points are edge targets stuck MM inside the part's rim "
                        "(base-plate x, y); the part's outline is derived from them and they are kept "
                        "however few views saw them (default 0: no edge targets; --outline wins)")
    p.add_argument("--outline", metavar="OUTLINE.json",
                   help="point clouds: the part's outline in base-plate x, y (mm; JSON [[x, y], ...] or "
                        "{\"outline\": [...]}, or CSV x,y lines); the surface is continued to it and it is the cut outline")


def read_outline(path: str) -> "np.ndarray":
    """The operator's part outline (k, 2) mm from a JSON or CSV file; ConfigError naming the file."""
    import numpy as np

    p = Path(path)
    try:
        text = p.read_text()
        if p.suffix.lower() == ".json":
            doc = json.loads(text)
            pts = np.asarray(doc["outline"] if isinstance(doc, dict) else doc, dtype=float)
        else:
            pts = np.loadtxt(text.splitlines(), delimiter=",", ndmin=2, dtype=float)
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ConfigError(f"--outline {path}: not a readable outline ({err})") from err
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3 or not np.all(np.isfinite(pts)):
        raise ConfigError(f"--outline {path}: expected at least 3 finite [x, y] points, got shape {pts.shape}")
    return pts


def select_points(loaded: Any, args: argparse.Namespace) -> tuple["np.ndarray", int, int, bool]:
    """The points of ``loaded`` (a :func:`cellctl.flatten.meshio.load_geometry` result) the surface is
    fitted to: reconstructed points seen in too few views left out (edge targets kept, when
    ``--edge-inset`` names them and no ``--outline`` is given), then the base plate's dots.
    Returns (points (n, 3) mm, few-view points dropped, plate points dropped, edge targets used).
    A mesh's vertices are returned as they are."""
    from cellctl.flatten.surface import MIN_POINTS, drop_few_view_points, drop_plate_points, rim_points

    if args.edge_inset < 0:
        raise ConfigError(f"--edge-inset {args.edge_inset}: give 0 (no edge targets) or the targets' inset, mm")
    points = loaded.vertices
    if not loaded.is_points:
        return points, 0, 0, False
    name = str(loaded.path)
    targets = args.edge_inset > 0 and not args.outline
    exempt = rim_points(points, None if args.keep_plate else args.min_height) if targets else None
    points, few_views = drop_few_view_points(name, points, args.min_views, exempt)
    dropped = 0
    if not args.keep_plate:
        points, dropped = drop_plate_points(points, args.min_height)
        if dropped and len(points) < MIN_POINTS:
            raise GeometryError(f"{name}: only {len(points)} of {len(loaded.vertices)} points lie above "
                                f"z = {args.min_height:g} mm; the rest are taken as base-plate dots "
                                "(--keep-plate or --min-height to change that)")
        if dropped:
            log.info("%s: %d of %d points below z = %g mm taken as base-plate dots", name, dropped,
                     len(loaded.vertices), args.min_height)
    return points, few_views, dropped, targets
