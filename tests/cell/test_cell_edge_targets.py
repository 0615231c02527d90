"""A ``--sim`` job measures the part's rim with edge targets and its pattern reaches the part's true
outline, with no operator outline: the whole chain import -> calibrate -> reconstruct -> model ->
flatten, measured against the simulator's true rim (``truth_geometry.outline``, computed here from
the scene, not read from the job), and the cut outline in the job's pattern.dxf against the exact
development of that rim."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely

from cellctl.cell import open_job
from cellctl.flatten.fitted import load_surface
from simulators.camera.scenes import make_scene
from simulators.camera.truth_geometry import develop, outline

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
    # the pattern's cut outline, as written to the DXF, is the exact development of the true rim
    # (a 300 x 296.7 mm rectangle) within 0.05 mm both ways, after the best rigid alignment
    cut = _dxf_cut_loop(job / "flatten" / "pattern.dxf")
    exact = develop(make_scene("cylinder"), np.column_stack([rim, np.zeros(len(rim))]))
    to_exact, from_exact = _aligned_distances(cut, exact)
    print(f"cut outline vs exact development: {to_exact:.4f} / {from_exact:.4f} mm")
    assert to_exact < 0.05 and from_exact < 0.05
    # the stage's key figures say the same
    flat = {s.name: s for s in open_job(job).status()}["flatten"].figures
    assert flat["part_covered_pct"] > 99.9 and flat["true_rim_gap_max_mm"] < 0.1


def _dxf_cut_loop(path: Path) -> np.ndarray:
    import ezdxf

    loops = [np.array([p[:2] for p in e.get_points("xy")]) for e in ezdxf.readfile(str(path)).modelspace()
             .query("LWPOLYLINE") if e.dxf.layer.upper() == "CUT" and e.closed]
    return max(loops, key=len)


def _aligned_distances(loop: np.ndarray, exact: np.ndarray) -> tuple[float, float]:
    """Largest distance (mm) from the closed polyline ``loop`` to the closed curve ``exact`` and back,
    after the rigid motion (a mirror allowed) that minimises the mean squared distance: started from
    each of the principal-axis alignments (a rectangle's four turns, mirrored or not)."""
    from scipy.optimize import minimize

    ring = shapely.LinearRing(exact)
    dense = np.asarray(shapely.LinearRing(loop).segmentize(0.5).coords)

    def place(q: np.ndarray, x: np.ndarray) -> np.ndarray:
        c, s = np.cos(x[0]), np.sin(x[0])
        return (q - q.mean(0)) @ np.array([[c, s], [-s, c]]) + exact.mean(0) + x[1:]

    def axis(q: np.ndarray) -> float:
        w, v = np.linalg.eigh(np.cov((q - q.mean(0)).T))
        return float(np.arctan2(v[1, -1], v[0, -1]))

    best = None
    for mirror in (1.0, -1.0):
        q = dense * [1.0, mirror]
        for turn in range(4):
            x0 = np.array([axis(exact) - axis(q) + turn * np.pi / 2, 0.0, 0.0])
            res = minimize(lambda x: float(np.mean(shapely.distance(shapely.points(place(q, x)), ring) ** 2)), x0,
                           method="Powell", options={"xtol": 1e-7, "ftol": 1e-12})
            if best is None or res.fun < best[0]:
                best = (res.fun, place(q, res.x))
    assert best is not None
    moved = best[1]
    exact_dense = np.asarray(ring.segmentize(0.5).coords)
    return (float(shapely.distance(shapely.points(moved), ring).max()),
            float(shapely.distance(shapely.points(exact_dense), shapely.LinearRing(moved)).max()))
