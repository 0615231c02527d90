"""The surface model as an artefact: measured points -> fitted B-spline surface + its outline.

:func:`model_surface` is the one fit that ``cellctl model`` writes (``--surface-out SURFACE.json``)
and ``cellctl flatten`` develops (given the SURFACE.json, or points, which it fits the same way):
outliers dropped (dots cut by the rim), a Delaunay mesh of the rest whose boundary is the measured
region's outline, a B-spline height field fitted to its vertices (continued to the part's outline
when one is given). :func:`surface_json` / :func:`load_surface` write and read it. Lengths mm.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cellctl.errors import ConfigError, GeometryError
from cellctl.flatten.bspline import BSplineSurface, drop_outliers, fit_bspline
from cellctl.flatten.edge_outline import edge_target_outline
from cellctl.flatten.extend import fit_to_outline
from cellctl.flatten.surface import EDGE_ROW_Z_TOL, PlaneFrame, delaunay_mesh, edge_row, row_height_deviation
from cellctl.flatten.topology import check_disk

FORMAT = "cellctl surface model"


@dataclass
class ModelSurface:
    """``surface``: the fitted B-spline; ``outline_uv`` (k, 2) mm: the cut outline in its parameter
    plane (the measured region's, or the part's given outline lifted onto the surface);
    ``measured_uv`` (m, 2) mm: the measured region's outline; ``info``: fit figures (JSON-able)."""

    surface: BSplineSurface
    outline_uv: np.ndarray
    measured_uv: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def outline_given(self) -> bool:
        return bool(self.info.get("outline_given"))


def model_surface(points: np.ndarray, outline_xy: np.ndarray | None = None, name: str = "points",
                  edge_inset: float = 0.0) -> ModelSurface:
    """Fit the surface model to measured ``points`` (n, 3) mm (base-plate frame); ``outline_xy``
    (k, 2) mm: the part's outline in base-plate x, y, to which the surface is continued. Without one,
    ``edge_inset`` > 0 mm says the outermost points are edge targets that far inside the rim (in
    x, y): the outline is derived from them (:func:`edge_target_outline`)."""
    p, outliers = drop_outliers(np.asarray(points, dtype=float))
    misread = 0
    if outline_xy is None and edge_inset > 0:   # targets off the smooth run of their row: mis-measured
        for _ in range(20):
            loop = edge_row(p)
            dev = row_height_deviation(p[loop])
            if not np.nanmax(dev, initial=0.0) > EDGE_ROW_Z_TOL:
                break
            p = np.delete(p, loop[int(np.nanargmax(dev))], axis=0)
            misread += 1
    v, f, _ = delaunay_mesh(p)
    boundary = check_disk(v, f, name)
    source = "operator" if outline_xy is not None else "edge targets" if edge_inset > 0 else "dots"
    if outline_xy is None and edge_inset > 0:          # the row's outline, missed targets bridged
        row = p[edge_row(p)]
        outline_xy = edge_target_outline(row[:, :2], edge_inset)
    info: dict = {"outliers_dropped": outliers, "data_vertices": int(len(v)), "data_faces": int(len(f)),
                  "outline_given": outline_xy is not None, "outline_source": source}
    if source == "edge targets":
        info.update(edge_inset_mm=float(edge_inset), edge_targets=int(len(row)), edge_targets_dropped=misread)
    if outline_xy is None:
        surf = fit_bspline(v)
        measured = surf.frame.to_plane(v[boundary])[:, :2]
        outline_uv = measured
    else:
        import shapely

        surf, outline_uv, how = fit_to_outline(v, outline_xy)
        info["continued_with"] = how
        measured = surf.frame.to_plane(v[boundary])[:, :2]
        # how far the given outline lies beyond the measured points (there the surface is continued)
        data = shapely.Polygon(measured).buffer(0)
        gap = np.where(shapely.contains_xy(data, outline_uv[:, 0], outline_uv[:, 1]), 0.0,
                       shapely.distance(shapely.points(outline_uv), data))
        info.update(outline_beyond_data_max_mm=float(gap.max()), outline_beyond_data_mean_mm=float(gap.mean()))
    info.update(rms_mm=surf.rms, max_residual_mm=surf.max_residual, n_coef=list(surf.coef.shape))
    return ModelSurface(surf, outline_uv, measured, info)


def surface_json(model: ModelSurface) -> str:
    """The model as JSON text (every array written out; units mm)."""
    s = model.surface
    doc = {"format": FORMAT, "version": 1, "units": "mm",
           "frame": {"origin": s.frame.origin.tolist(), "axes": s.frame.axes.tolist()},
           "bspline": {"degree": 3, "tu": s.tu.tolist(), "tv": s.tv.tolist(), "coef": s.coef.tolist(),
                       "extent": list(s.extent) if s.extent is not None else None,
                       "rms_mm": s.rms, "max_residual_mm": s.max_residual},
           "outline_uv": model.outline_uv.tolist(), "measured_uv": model.measured_uv.tolist(), "info": model.info}
    return json.dumps(doc) + "\n"


def is_surface_file(path: str | Path) -> bool:
    """True when ``path`` is a .json file (a surface model is the only JSON flatten input)."""
    return Path(path).suffix.lower() == ".json"


def load_surface(path: str | Path) -> ModelSurface:
    """Read a surface model written by :func:`surface_json`; ConfigError naming the file otherwise."""
    p = Path(path)
    try:
        doc = json.loads(p.read_text())
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise ValueError(f"not a {FORMAT} (write one with `cellctl model --surface-out`)")
        b = doc["bspline"]
        frame = PlaneFrame(np.asarray(doc["frame"]["origin"], float), np.asarray(doc["frame"]["axes"], float))
        coef = np.asarray(b["coef"], float)
        tu, tv = np.asarray(b["tu"], float), np.asarray(b["tv"], float)
        if coef.ndim != 2 or len(tu) != coef.shape[0] + 4 or len(tv) != coef.shape[1] + 4 or frame.axes.shape != (3, 3):
            raise ValueError("inconsistent B-spline sizes")
        ext = tuple(float(x) for x in b["extent"]) if b.get("extent") else None
        surf = BSplineSurface(frame, tu, tv, coef, float(b["rms_mm"]), float(b["max_residual_mm"]), ext)  # type: ignore[arg-type]
        outline = np.asarray(doc["outline_uv"], float)
        measured = np.asarray(doc["measured_uv"], float)
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such surface model") from None
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ConfigError(f"{p}: not a readable surface model ({err})") from err
    if outline.ndim != 2 or outline.shape[1] != 2 or len(outline) < 3:
        raise GeometryError(f"{p}: the surface model's outline has shape {outline.shape}, need (k>=3, 2)")
    return ModelSurface(surf, outline, measured, dict(doc.get("info") or {}))
