"""flatten: develop the model stage's fitted surface (model/surface.json) into the cutting pattern
(``cellctl flatten SURFACE.json``): pattern.dxf,
the Table-2 report (one row per iteration, streamed as progress), the distortion map, the flat mesh.
On a simulated job (JOB/sim-truth.json, written by ``cellctl job new --sim``, holds the part's true
rim) the key figures also say how far the pattern reaches against it."""

from __future__ import annotations

import json

from cellctl.cell.steps._cli import call


def run(ctx) -> dict:  # type: ignore[no-untyped-def]
    p = ctx.params
    extra = ["--stretch-limit", f"{p['stretch_limit']}%"] if p["stretch_limit"] > 0 else []
    if p["angle_weight"] > 0:                     # 0: the solver's automatic weight
        extra += ["--angle-weight", p["angle_weight"]]
    call("flatten", ctx.job.artefact("model", "surface"), "-o", ctx.output("pattern"),
         "--report", ctx.output("report"), "--map", ctx.output("map"), "--flat-mesh", ctx.output("flat_mesh"),
         "--grid", p["grid"], "--curve-weight", p["curve_weight"],
         "--max-iter", p["max_iter"], "--tolerance", p["tolerance"], *extra)
    rep = json.loads(ctx.output("report").read_text())
    fin = rep["final"]
    fig = {"iterations": len(rep["iterations"]) - 1, "size_mm": [round(v, 2) for v in rep["size_mm"]],
           "distance_mean_pct": fin["dist_mean"], "distance_max_pct": fin["dist_max"],
           "angle_mean_pct": fin["angle_mean"], "area_change_pct": rep.get("area_change_pct")}
    fit = rep.get("surface_fit") or {}
    fig["outline"] = {"operator": "given", "edge targets": "edge targets"}.get(
        fit.get("outline_source") or ("operator" if fit.get("outline_given") else ""), "measured dots")
    if "outline_beyond_data_max_mm" in fit:           # how far the cut outline reaches beyond the dots
        fig["outline_beyond_dots_max_mm"] = round(fit["outline_beyond_data_max_mm"], 2)
    truth = ctx.job.root / "sim-truth.json"
    if truth.is_file():
        fig.update(_reach(json.loads(truth.read_text()).get("rim"), ctx.job.artefact("model", "surface")))
    if "stretch" in rep:
        fig["stretch_exceeded"] = bool(rep["stretch"]["exceeded"])
    return fig


def _reach(rim, surface_json) -> dict:  # type: ignore[no-untyped-def]
    """The pattern's outline (on the model's surface, base-plate x, y) against the part's true rim
    ``rim`` ([[x, y], ...] mm, closed polygon): the rim's largest and mean distance from it (mm), and
    the share of the part it covers."""
    if not rim or len(rim) < 3:
        return {}
    import numpy as np
    import shapely

    from cellctl.flatten.fitted import load_surface

    model = load_surface(surface_json)
    s, uv = model.surface, model.outline_uv
    xy = s.frame.from_plane(np.column_stack([uv, s.height(uv[:, 0], uv[:, 1])]))[:, :2]
    rim = np.asarray(rim, dtype=float)
    part, pattern = shapely.Polygon(rim), shapely.Polygon(xy).buffer(0)
    gap = shapely.distance(shapely.points(rim), pattern.exterior)
    return {"true_rim_gap_max_mm": round(float(gap.max()), 3), "true_rim_gap_mean_mm": round(float(gap.mean()), 3),
            "part_covered_pct": round(float(pattern.intersection(part).area / part.area * 100), 2)}
