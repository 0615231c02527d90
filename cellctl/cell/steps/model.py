"""model: the measured points to a Delaunay surface mesh (smoothed), the fitted B-spline surface
model (surface.json, which flatten develops) and its isoparametric grid (``cellctl model``), plus a
picture of the point cloud and the mesh for the report."""

from __future__ import annotations

import json

from cellctl.cell.steps._cli import call


def run(ctx) -> dict:  # type: ignore[no-untyped-def]
    import contextlib
    import io

    from cellctl.cell.pictures import model_picture

    p = ctx.params
    part = ctx.job.root / "outline.json"                 # the operator's outline of the part, when given
    extra = ["--outline", part] if part.is_file() else []
    targets = not extra and p["edge_inset"] > 0          # the outline from the edge targets
    inset = ["--edge-inset", p["edge_inset"]] if targets else []
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        call("model", ctx.job.artefact("reconstruct", "points"), "-o", ctx.output("mesh"),
             "--smooth", p["smooth"], "--smooth-iterations", p["smooth_iterations"],
             "--max-edge-factor", p["max_edge_factor"], "--min-height", p["min_height"],
             "--grid", p["grid"], "--grid-out", ctx.output("grid"), "--surface-out", ctx.output("surface"), *extra, *inset)
    info = json.loads(buf.getvalue().strip().splitlines()[-1])
    ctx.output("report").write_text(json.dumps(info, indent=1) + "\n")
    ctx.progress(0.8, "drawing the model")
    model_picture(ctx.job.artefact("reconstruct", "points"), ctx.output("mesh"), ctx.output("picture"))
    fig = {k: info[k] for k in ("points", "vertices", "faces", "fit_rms_mm", "fit_max_residual_mm", "n_coef",
                                "outliers_dropped", "outline_beyond_data_max_mm", "continued_with", "edge_targets")
           if k in info}
    fig["outline"] = ("given (outline.json)" if extra else
                      f"edge targets ({p['edge_inset']:g} mm inset)" if targets else "measured dots")
    return fig
