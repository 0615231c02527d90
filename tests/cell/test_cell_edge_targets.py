"""A ``--sim`` job measures the part's rim with edge targets and its pattern reaches the part's true
outline, with no operator outline: the whole chain import -> calibrate -> reconstruct -> model ->
flatten, measured against the simulator's true rim (``truth_geometry.outline``, computed here from
the scene, not read from the job)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely

from cellctl.cell import open_job
from cellctl.flatten.fitted import load_surface
from simulators.camera.scenes import make_scene
from simulators.camera.truth_geometry import outline

from .conftest import cellctl


@pytest.mark.slow
def test_a_sim_job_measures_the_rim_and_reaches_it(tmp_path: Path) -> None:
    job = tmp_path / "job"
    cellctl("job", "new", job, "--sim", "cylinder", "--grab", 12)          # full resolution, 12 views
    inset = open_job(job).params("model")["edge_inset"]
    assert inset > 0                                                        # the default capture has them
    cellctl("run", job, "--until", "flatten", "--quiet", timeout=600)
    report = json.loads((job / "flatten" / "flatten.json").read_text())
    assert report["surface_fit"]["outline_source"] == "edge targets"
    model = load_surface(job / "model" / "surface.json")
    s, uv = model.surface, model.outline_uv
    xy = s.frame.from_plane(np.column_stack([uv, s.height(uv[:, 0], uv[:, 1])]))[:, :2]
    rim = outline(make_scene("cylinder"), 800)
    part, pattern = shapely.Polygon(rim), shapely.Polygon(xy).buffer(0)
    # the derived outline follows the true rim both ways within 0.1 mm, and the pattern covers the part
    assert float(shapely.distance(shapely.points(rim), pattern.exterior).max()) < 0.1
    assert float(shapely.distance(shapely.points(xy), part.exterior).max()) < 0.1
    assert pattern.intersection(part).area / part.area > 0.999
    # the stage's key figures say the same
    flat = {s.name: s for s in open_job(job).status()}["flatten"].figures
    assert flat["part_covered_pct"] > 99.9 and flat["true_rim_gap_max_mm"] < 0.1
