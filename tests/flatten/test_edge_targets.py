"""Edge targets: the part's outline measured from uncoded round targets stuck along its rim.

The synthetic cylinder (12 views at 1536x1024, the default 12 mm grid there, 2.5 mm dots) carries a
row of edge targets 5 mm inside its rim (every 15 mm) (``simulators.camera.edge_targets``); it is reconstructed
with the true camera, and the outline that ``cellctl model --edge-inset`` derives from the
reconstructed targets is checked against the simulator's true rim (``truth_geometry.outline``), and
the pattern against the exact development of the whole part. Full size (24 views at 3072x2048, 6 mm
grid, 3 mm inset): bench/cell_metrology.py.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely

from cellctl.cli import main
from cellctl.flatten.fitted import load_surface
from cellctl.flatten.surface_pattern import develop_surface
from cellctl.photogrammetry.camera_model import CameraModel, save_camera
from cellctl.photogrammetry.report import read_ply_points
from simulators.camera.scenes import make_scene
from simulators.camera.simulator import SimSettings, dense_dot_grid, edge_inset_for, simulate
from simulators.camera.truth_geometry import develop, outline, rigid_align

RES = (1536, 1024)


@pytest.fixture(scope="module")
def capture(tmp_path_factory):  # type: ignore[no-untyped-def]
    """(work folder, truth, inset mm): the cylinder with edge targets, reconstructed."""
    root = tmp_path_factory.mktemp("rim")
    pitch, radius = dense_dot_grid(RES)
    truth = simulate(root / "frames", SimSettings(scene="cylinder", views=12, seed=0, resolution=RES, calib_views=0,
                                                  dot_pitch=pitch, dot_radius=radius, edge_targets=True))
    save_camera(CameraModel(np.array(truth["K"]), np.array(truth["dist"]), tuple(truth["image_size"])),
                root / "camera.json")
    assert main(["reconstruct", str(root / "frames"), "--camera", str(root / "camera.json"), "-o",
                 str(root / "model")]) == 0
    return root, truth, edge_inset_for(radius)


def test_the_simulator_sticks_targets_along_the_rim(capture) -> None:
    _, truth, inset = capture
    scene = make_scene("cylinder")
    tgt = np.asarray(truth["dots"])[truth["edge_targets"]["ids"]]
    assert truth["edge_targets"]["inset_mm"] == inset == 5.0 and truth["edge_targets"]["spacing_mm"] == 15.0
    rim = shapely.Polygon(outline(scene, 800)).exterior
    d = shapely.distance(shapely.points(tgt[:, :2]), rim)
    assert np.allclose(d, inset, atol=1e-6)                                 # in base-plate x, y
    assert np.allclose(tgt[:, 2], scene.f(tgt[:, 0], tgt[:, 1]))          # on the surface
    # every corner of the inset rectangle carries one, and each has a neighbour at most 15 mm away
    gaps = np.linalg.norm(tgt[:, None, :2] - tgt[None, :, :2], axis=2) + 1e9 * np.eye(len(tgt))
    assert gaps.min(axis=1).max() <= 15.0 + 1e-6
    for cx in (-150 + inset, 150 - inset):
        for cy in (-128 + inset, 128 - inset):
            assert np.min(np.hypot(tgt[:, 0] - cx, tgt[:, 1] - cy)) < 1e-6
    # no projected dot is left within the band the targets sit in
    others = np.delete(np.asarray(truth["dots"]), truth["edge_targets"]["ids"], axis=0)
    on = np.asarray([k == "surface" for k in truth["dot_on"]])
    on = np.delete(on, truth["edge_targets"]["ids"])
    assert shapely.distance(shapely.points(others[on, :2]), rim).min() > inset + 2 * 2.5


def test_outline_from_edge_targets_reaches_the_true_rim(capture, tmp_path, capsys) -> None:
    root, truth, inset = capture
    scene = make_scene("cylinder")
    tgt = np.asarray(truth["dots"])[truth["edge_targets"]["ids"]]
    pts, cols = read_ply_points(root / "model" / "points.ply")
    gap = np.min(np.linalg.norm(pts[None] - tgt[:, None], axis=2), axis=1)
    print(f"{int((gap < 0.5).sum())} of {len(tgt)} targets reconstructed, max {gap[gap < 0.5].max():.4f} mm off")
    # at half resolution a few beside the rim on the steep sides are lost (seen steeply, too few good
    # images; 69 of 74 before the steep images counted for less and their local surfaces were fixed)
    assert (gap < 0.5).sum() >= 0.94 * len(tgt)
    surface = tmp_path / "surface.json"
    assert main(["model", str(root / "model"), "-o", str(tmp_path / "mesh.ply"), "--edge-inset", str(inset),
                 "--surface-out", str(surface)]) == 0
    info = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert info["outline_source"] == "edge targets" and info["edge_targets"] >= 0.9 * len(tgt)
    model = load_surface(surface)
    assert model.info["edge_targets_dropped"] <= 1    # the row-height check peeled 20 across a missed one
    s, uv = model.surface, model.outline_uv
    xy = s.frame.from_plane(np.column_stack([uv, s.height(uv[:, 0], uv[:, 1])]))[:, :2]
    rim = outline(scene, 800)
    part, pattern = shapely.Polygon(rim), shapely.Polygon(xy)
    off = shapely.distance(shapely.points(xy), part.exterior)               # the outline to the true rim
    reach = shapely.distance(shapely.points(rim), pattern.exterior)         # the true rim to the outline
    cover = pattern.intersection(part).area / part.area
    print(f"derived outline vs true rim: max {off.max():.4f} mm, rim gap max {reach.max():.4f} mm, "
          f"{cover * 100:.3f} % of the part")
    assert off.max() < 0.1 and reach.max() < 0.1 and cover > 0.999
    # the whole pattern (nodes inside and the cut outline) against the exact development
    fl = develop_surface(model, (40, 40))
    inside = shapely.contains_xy(shapely.Polygon(fl.outline_3d[:, :2]).buffer(-1e-6), fl.vertices[:, 0],
                                 fl.vertices[:, 1])
    pts2d = np.concatenate([fl.flat[inside], fl.outline])
    exact = develop(scene, np.concatenate([fl.vertices[inside], fl.outline_3d]))
    moved, _ = rigid_align(pts2d, exact)
    dev = np.linalg.norm(moved - exact, axis=1)
    print(f"pattern vs exact development: nodes max {dev[:inside.sum()].max():.4f}, outline max "
          f"{dev[inside.sum():].max():.4f} mm")
    # half resolution, 12 mm grid, 2.5 mm targets: where targets along the steep sides were not matched the
    # surface is continued over the 12 mm band the projector leaves free (full size: bench/cell_metrology.py)
    assert dev.max() < 0.3


def test_a_missed_corner_target_and_a_stray_point_do_not_bend_the_outline() -> None:
    """A row of targets 3 mm inside a 300 x 200 mm rectangle, 10 mm apart, over a grid of dots: the
    corner target at (+147, -97) missing, a run of four along the top missing, and one stray point
    20 mm beyond the rim. The derived outline is the rectangle (checked against it, not the code)."""
    from cellctl.flatten.fitted import edge_target_outline
    from cellctl.flatten.surface import edge_row

    inset, hx, hy = 3.0, 150.0, 100.0
    ax, ay = hx - inset, hy - inset
    t = np.linspace(0, 1, 30, endpoint=False)
    row = np.concatenate([np.column_stack([-ax + 2 * ax * t, np.full(30, -ay)]),
                          np.column_stack([np.full(30, ax), -ay + 2 * ay * t]),
                          np.column_stack([ax - 2 * ax * t, np.full(30, ay)]),
                          np.column_stack([np.full(30, -ax), ay - 2 * ay * t])])
    keep = ~np.all(np.isclose(row, [ax, -ay]), axis=1)                      # the missed corner
    keep &= ~((np.abs(row[:, 1] - ay) < 1e-9) & (np.abs(row[:, 0]) < 20))     # a missed run on top
    gx, gy = np.meshgrid(np.arange(-hx + 9, hx - 8, 6.0), np.arange(-hy + 9, hy - 8, 6.0))
    pts2 = np.concatenate([row[keep], np.column_stack([gx.ravel(), gy.ravel()]), [[0.0, -hy - 20]]])
    pts = np.column_stack([pts2, 0.001 * pts2[:, 0] ** 2 / 100])              # a gently curved sheet
    found = pts[edge_row(pts)]
    assert len(found) == keep.sum()                       # the targets alone: no inner dot, no stray
    out = edge_target_outline(found[:, :2], inset)
    rect = shapely.box(-hx, -hy, hx, hy)
    assert shapely.distance(shapely.points(out), rect.exterior).max() < 1e-6
    assert shapely.Polygon(out).symmetric_difference(rect).area < 1e-3


def half_resolution_cylinder() -> tuple[np.ndarray, np.ndarray, float]:
    """The half-resolution cylinder's true edge targets (m, 3) mm (the simulator's centres: 5 mm inset,
    15 mm apart, lifted onto the scene's surface), the projected dots (12 mm grid) outside the band the
    simulator blanks (n, 3) mm (the simulator's grid), and the inset mm."""
    from simulators.camera.edge_targets import target_centres
    from simulators.camera.render import DotGrid

    scene = make_scene("cylinder")
    pitch, radius = dense_dot_grid(RES)
    inset = edge_inset_for(radius)
    tc = target_centres(scene, inset, 15.0)
    grid = DotGrid(pitch, pitch / 2, radius, 0.35, (-150.0, 150.0, -128.0, 128.0)).centres()   # as build_scene
    band = inset + 2 * (radius + 3 * 0.35)                   # as the simulator blanks the projector
    rim = shapely.Polygon(outline(scene, 800))
    g = grid[shapely.contains_xy(rim, grid[:, 0], grid[:, 1])
             & (shapely.distance(shapely.points(grid), rim.exterior) >= band)]
    return (np.column_stack([tc, scene.f(tc[:, 0], tc[:, 1])]), np.column_stack([g, scene.f(g[:, 0], g[:, 1])]),
            inset)


def test_a_missed_target_beside_the_steep_end_does_not_peel_its_row() -> None:
    """The half-resolution cylinder's true row over its dots, the target at (145, 108.5) beside the
    53-degree end missed (as the reconstruction often missed it) and one target 0.5 mm too high. Only
    the high one is dropped, and the outline is the true rim. (Judged across the gap, the row's
    quadratic missed the circular end by 0.27 mm; each drop widened the gap for the next: 20 targets
    peeled, a 34.7 mm rim gap.)"""
    from cellctl.flatten.fitted import model_surface

    targets, dots, inset = half_resolution_cylinder()
    missed = np.all(np.isclose(targets[:, :2], [145.0, 108.5], atol=0.1), axis=1)
    high = np.all(np.isclose(targets[:, :2], [-145.0, 36.2], atol=0.1), axis=1)
    assert missed.sum() == 1 and high.sum() == 1
    targets[high, 2] += 0.5
    model = model_surface(np.concatenate([targets[~missed], dots]), edge_inset=inset)
    assert model.info["edge_targets_dropped"] == 1 and model.info["edge_targets"] == len(targets) - 2
    s, uv = model.surface, model.outline_uv
    xy = s.frame.from_plane(np.column_stack([uv, s.height(uv[:, 0], uv[:, 1])]))[:, :2]
    rim = outline(make_scene("cylinder"), 800)
    assert shapely.distance(shapely.points(rim), shapely.Polygon(xy).exterior).max() < 0.01
    assert shapely.distance(shapely.points(xy), shapely.Polygon(rim).exterior).max() < 0.01


def test_the_local_surface_at_an_edge_target_is_the_part_s_own() -> None:
    """The perspective correction lifts each dot onto its local surface (``dot_bias.local_surfaces``);
    at the half-resolution cylinder's edge targets (true positions, 0.01 mm noise) its slope must be
    the scene's (53 degrees at the long sides). An edge target beside one row of dots has its
    neighbours at two offsets across the rim only, where a quadric's slope and curvature trade off
    freely: at (0, +-123) the slope came out up to 1.6 off (of 1.2), at the corners (a plane through
    their row neighbours) 0.15."""
    from cellctl.photogrammetry.dot_bias import local_surfaces

    targets, dots, _ = half_resolution_cylinder()
    pts = np.concatenate([targets, dots]) + np.random.default_rng(0).normal(0.0, 0.01, (len(targets) + len(dots), 3))
    s = local_surfaces(pts)[:len(targets)]
    gx, gy = make_scene("cylinder").grad(targets[:, 0], targets[:, 1])
    assert np.hypot(s[:, 0] - gx, s[:, 1] - gy).max() < 0.05
