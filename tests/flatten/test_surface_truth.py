"""The surface model and the pattern against the synthetic scenes' analytic truth.

A fast version of bench/cell_metrology.py: the cylinder rendered with the default dense dot grid
(12 views at 1536x1024, so the grid is 12 mm, ~480 dots), reconstructed with the true camera, then the
B-spline model and its 40x40 development are compared with the true cylinder and its exact
development (``simulators/camera/truth_geometry``, independent of cellctl's modelling). The cone is
checked on points sampled from its true surface (with 0.01 mm noise), against its exact development.
Full-size figures (24 views at 3072x2048, 6 mm grid): bench/cell_metrology.py.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely

from cellctl.cli import main
from cellctl.flatten.bspline import sample_inside
from cellctl.flatten.extend import fit_to_outline
from cellctl.flatten.surface import drop_few_view_points, drop_plate_points
from cellctl.flatten.surface_pattern import flatten_surface
from cellctl.photogrammetry.camera_model import CameraModel, save_camera
from cellctl.photogrammetry.report import read_ply_points
from simulators.camera.scenes import make_scene
from simulators.camera.truth_geometry import develop, outline, rigid_align, surface_distance

RES = (1536, 1024)


@pytest.fixture(scope="module")
def cylinder_points(tmp_path_factory) -> np.ndarray:
    """Reconstructed dots of the cylinder above the plate (mm), default (dense) grid for the frame size."""
    from simulators.camera.simulator import SimSettings, dense_dot_grid, simulate

    root = tmp_path_factory.mktemp("cyl")
    pitch, radius = dense_dot_grid(RES)
    truth = simulate(root / "frames", SimSettings(scene="cylinder", views=12, seed=2, resolution=RES, calib_views=0,
                                                  dot_pitch=pitch, dot_radius=radius))
    save_camera(CameraModel(np.array(truth["K"]), np.array(truth["dist"]), tuple(truth["image_size"])),
                root / "camera.json")
    assert main(["reconstruct", str(root / "frames"), "--camera", str(root / "camera.json"), "-o",
                 str(root / "model")]) == 0
    report = json.loads((root / "model" / "report.json").read_text())
    # dense and uncoded, yet matched without ambiguity: every point is one true dot, measured to 0.1 mm
    assert report["truth"]["matched"] >= 0.9 * len([k for k in truth["dot_on"] if k == "surface"])
    assert report["truth"]["error_mm"]["max_3d"] < 0.1
    ply = root / "model" / "points.ply"
    pts, _ = drop_few_view_points(str(ply), read_ply_points(ply)[0])   # as cellctl flatten does
    return drop_plate_points(pts, 0.5)[0]


def _nodes_vs_development(scene, fl) -> float:
    """Largest distance (mm) between the developed grid nodes inside the pattern outline and the
    exact development of the true surface there, after the best rigid alignment."""
    poly = shapely.Polygon(fl.outline_3d[:, :2]).buffer(-1e-6)
    inside = shapely.contains_xy(poly, fl.vertices[:, 0], fl.vertices[:, 1])
    exact = develop(scene, fl.vertices[inside])
    moved, _ = rigid_align(fl.flat[inside], exact)
    return float(np.linalg.norm(moved - exact, axis=1).max())


@pytest.mark.slow
def test_cylinder_model_surface_follows_the_true_surface(cylinder_points) -> None:
    scene = make_scene("cylinder")
    fl = flatten_surface(cylinder_points, None, (40, 40))
    region = fl.surface.frame.to_plane(fl.outline_3d)[:, :2]          # the measured region
    d = surface_distance(scene, sample_inside(fl.surface, region, 1.0))
    dots = surface_distance(scene, cylinder_points)
    print(f"model surface max {np.abs(d).max():.4f} rms {np.sqrt(np.mean(d ** 2)):.4f} mm; dots max "
          f"{np.abs(dots).max():.4f} mm; B-spline {fl.surface.coef.shape}")
    # at half resolution and a 12 mm grid (full size: 0.05 mm goal, see bench/cell_metrology.py);
    # with the former 50 mm grid the model was off by up to 1.3 mm (RMS 0.3 mm)
    assert np.abs(d).max() < 0.15 and np.sqrt(np.mean(d ** 2)) < 0.03


@pytest.mark.slow
def test_cylinder_pattern_equals_its_exact_development(cylinder_points) -> None:
    scene = make_scene("cylinder")
    fl = flatten_surface(cylinder_points, None, (40, 40))
    dev = _nodes_vs_development(scene, fl)
    print(f"developed nodes vs exact development: max {dev:.4f} mm")
    assert dev < 0.06          # half resolution, 12 mm grid (full size: 0.05 mm goal, bench/cell_metrology.py)


@pytest.mark.slow
def test_operator_outline_reaches_the_part(cylinder_points) -> None:
    scene = make_scene("cylinder")
    rim = outline(scene, 400)
    measured = flatten_surface(cylinder_points, None, (40, 40))
    given = flatten_surface(cylinder_points, None, (40, 40), outline_xy=rim)
    part = shapely.Polygon(rim)
    cover = [shapely.Polygon(f.outline_3d[:, :2]).intersection(part).area / part.area for f in (measured, given)]
    gap = shapely.distance(shapely.points(rim), shapely.Polygon(given.outline_3d[:, :2]).exterior)
    print(f"pattern covers {cover[0] * 100:.1f} % of the part from the dots alone, {cover[1] * 100:.2f} % with the outline")
    assert cover[0] < 0.97 and cover[1] > 0.9999 and gap.max() < 0.01
    # the pattern's area against the exact development of the whole part (flat rectangle 300 mm x arc)
    area = shapely.Polygon(given.outline).area
    exact = shapely.Polygon(develop(scene, np.column_stack([rim, np.zeros(len(rim))]))).area
    print(f"pattern area {area:.0f} mm^2, exact development {exact:.0f} mm^2 ({(area / exact - 1) * 100:+.3f} %)")
    assert abs(area / exact - 1) < 0.003


def test_cone_pattern_equals_its_exact_development() -> None:
    """Points on the true cone every ~6 mm (the full-size default grid) with 0.01 mm noise."""
    scene = make_scene("cone")
    rng = np.random.default_rng(4)
    u, v = np.meshgrid(np.linspace(0.01, 0.99, 50), np.linspace(0.02, 0.98, 45))
    x, y = scene.xy(u.ravel(), v.ravel())
    pts = scene.point(x, y) + rng.normal(0, 0.01, (len(x), 3))
    fl = flatten_surface(pts, None, (40, 40))
    d = surface_distance(scene, sample_inside(fl.surface, fl.surface.frame.to_plane(fl.outline_3d)[:, :2], 2.0))
    dev = _nodes_vs_development(scene, fl)
    print(f"cone: model surface max {np.abs(d).max():.4f} mm; developed nodes vs exact development max {dev:.4f} mm")
    assert np.abs(d).max() < 0.05 and dev < 0.05


@pytest.mark.parametrize("name", ["cylinder", "cone", "sphere", "sculpture"])
def test_outline_fit_continues_the_surface_to_the_rim(name: str) -> None:
    """Dots (0.01 mm noise) stop 3-5 mm short of the rim; with the outline the surface is continued.
    On the quadrics the best-fit quadric's prior carries the steep sides on as they turn (the light
    third-derivative penalty alone left the rim 0.066-0.080 mm off on the cylinder and cone); on the
    sculpture the few control points that extrapolate best are refined where the dots lie (10x10
    alone missed its curvature step by 0.108 mm)."""
    scene = make_scene(name)
    rng = np.random.default_rng(1)
    u, v = np.meshgrid(np.linspace(3 / 300, 1 - 3 / 300, 50), np.linspace(5 / 256, 1 - 5 / 256, 43))
    x, y = scene.xy(u.ravel(), v.ravel())
    surf, uv, how = fit_to_outline(scene.point(x, y) + rng.normal(0, 0.01, (len(x), 3)), outline(scene, 200))
    on_rim = surf.frame.from_plane(np.column_stack([uv, surf.height(uv[:, 0], uv[:, 1])]))
    assert np.abs(on_rim[:, :2] - outline(scene, 200)).max() < 1e-4          # over the rim exactly
    off = np.abs(surface_distance(scene, on_rim)).max()
    inside = np.abs(surface_distance(scene, sample_inside(surf, uv, 2.0))).max()
    print(f"{name} ({how}): continued surface max {inside:.4f} mm off the true surface, on the rim {off:.4f} mm")
    assert off < 0.04 and inside < 0.05
    assert ("quadric prior" in how) == (name != "sculpture")          # the sculpture is no quadric


def test_truth_development_is_isometric() -> None:
    """The oracle itself: short distances on the surface equal those in its development."""
    rng = np.random.default_rng(0)
    for name in ("cylinder", "cone"):
        scene = make_scene(name)
        u = rng.uniform(0.02, 0.98, (500, 2))
        x, y = scene.xy(u[:, 0], u[:, 1])
        d = rng.normal(size=(500, 2)) * 0.3
        a, b = scene.point(x, y), scene.point(x + d[:, 0], y + d[:, 1])
        ratio = np.linalg.norm(develop(scene, a) - develop(scene, b), axis=1) / np.linalg.norm(a - b, axis=1)
        assert np.abs(ratio - 1).max() < 1e-4


def test_flatten_cli_outline_option(tmp_path, capsys) -> None:
    from tests.flatten.conftest import write_points_ply

    scene = make_scene("cylinder")
    u, v = np.meshgrid(np.linspace(0.02, 0.98, 30), np.linspace(0.03, 0.97, 26))
    x, y = scene.xy(u.ravel(), v.ravel())
    ply = write_points_ply(tmp_path / "points.ply", scene.point(x, y))
    (tmp_path / "outline.json").write_text(json.dumps({"outline": outline(scene, 200).tolist()}))
    assert main(["flatten", str(ply), "-o", str(tmp_path / "p.dxf"), "--outline", str(tmp_path / "outline.json"),
                 "--report", str(tmp_path / "r.json")]) == 0
    size = json.loads((tmp_path / "r.json").read_text())["size_mm"]
    exact = develop(scene, np.column_stack([outline(scene, 400), np.zeros(400)]))
    assert abs(max(size) - np.ptp(exact, axis=0).max()) < 0.5
    (tmp_path / "bad.json").write_text("[[1, 2]]")
    assert main(["flatten", str(ply), "-o", str(tmp_path / "q.dxf"), "--outline", str(tmp_path / "bad.json")]) != 0
    assert "--outline" in capsys.readouterr().err.strip().splitlines()[-1]
    assert not (tmp_path / "q.dxf").exists()


def test_model_leaves_out_points_few_views_saw(tmp_path, capsys) -> None:
    """Points of a reconstruction seen in fewer than 5 views (rim slivers) stay out of the model."""
    from cellctl.photogrammetry.report import write_ply

    scene = make_scene("cylinder")
    u, v = np.meshgrid(np.linspace(0.02, 0.98, 30), np.linspace(0.03, 0.97, 26))
    x, y = scene.xy(u.ravel(), v.ravel())
    good = scene.point(x, y)
    bad = scene.point(np.linspace(-140, 140, 8), np.full(8, 127.5)) - [0.0, 0.0, 0.3]   # 0.3 mm under the rim
    pts = np.vstack([good, bad])
    views = np.r_[np.full(len(good), 9), np.full(len(bad), 3)]
    write_ply(tmp_path / "points.ply", pts, np.full((len(pts), 3), 0.005), views)
    assert main(["model", str(tmp_path), "-o", str(tmp_path / "s.ply"), "--grid", "20x20",
                 "--grid-out", str(tmp_path / "g.obj")]) == 0
    info = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert info["few_view_points_dropped"] == 8 and info["fit_max_residual_mm"] < 0.01
    assert main(["model", str(tmp_path), "-o", str(tmp_path / "s2.ply"), "--min-views", "0"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["few_view_points_dropped"] == 0


def test_the_surface_model_file_is_what_flatten_develops(tmp_path, capsys) -> None:
    """`cellctl model --surface-out` writes the fitted surface; `cellctl flatten SURFACE.json` develops
    exactly it (its pattern equals the in-memory development of the points), and a JSON that is not a
    surface model is refused in one line with nothing written."""
    from tests.flatten.conftest import write_points_ply

    from cellctl.flatten.fitted import load_surface, model_surface

    scene = make_scene("cylinder")
    u, v = np.meshgrid(np.linspace(0.02, 0.98, 30), np.linspace(0.03, 0.97, 26))
    x, y = scene.xy(u.ravel(), v.ravel())
    ply = write_points_ply(tmp_path / "points.ply", scene.point(x, y))
    assert main(["model", str(ply), "-o", str(tmp_path / "mesh.ply"), "--surface-out", str(tmp_path / "s.json")]) == 0
    model = load_surface(tmp_path / "s.json")
    pts = read_ply_points(ply)[0]
    fresh = model_surface(pts)                                     # the same fit, to the points' precision
    q = np.random.default_rng(0).uniform(-100, 100, (50, 2))
    assert np.abs(model.surface.height(q[:, 0], q[:, 1]) - fresh.surface.height(q[:, 0], q[:, 1])).max() < 1e-5
    gap = np.linalg.norm(model.outline_uv[:, None] - fresh.outline_uv[None], axis=2)   # the same loop
    assert len(model.outline_uv) == len(fresh.outline_uv) and gap.min(1).max() < 1e-5
    assert main(["flatten", str(tmp_path / "s.json"), "-o", str(tmp_path / "p.dxf"), "--report", str(tmp_path / "r.json")]) == 0
    size = json.loads((tmp_path / "r.json").read_text())["size_mm"]
    assert size == pytest.approx(np.ptp(flatten_surface(pts, None, (40, 40)).outline, axis=0).tolist(), abs=0.01)
    d = surface_distance(scene, sample_inside(model.surface, model.measured_uv, 2.0))
    assert np.abs(d).max() < 0.01                                 # noise-free points: the file holds the true surface
    (tmp_path / "bad.json").write_text(json.dumps({"outline": [[0, 0], [1, 0], [0, 1]]}))
    capsys.readouterr()
    assert main(["flatten", str(tmp_path / "bad.json"), "-o", str(tmp_path / "q.dxf")]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a readable surface model" in err[0] and not (tmp_path / "q.dxf").exists()
