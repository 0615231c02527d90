"""`cellctl flatten` / `cellctl model` end to end: files written, DXF read back, bad input refused."""

from __future__ import annotations

import json
from pathlib import Path

import ezdxf
import numpy as np
import pytest
import shapely
import trimesh
from PIL import Image

from cellctl.cli import main
from cellctl.flatten.bspline import fit_bspline
from cellctl.flatten.meshio import write_mesh
from cellctl.flatten.shapes import cone_patch
from cellctl.flatten.topology import check_disk

from .remeasure import edge_strain_pct


def _perimeter(p: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(np.vstack([p, p[:1]]), axis=0), axis=1).sum())


def _cut_loops(doc) -> list[np.ndarray]:
    loops = []
    for e in doc.modelspace().query("LWPOLYLINE"):
        if e.dxf.layer == "CUT":
            assert e.closed
            loops.append(np.array([(x, y) for x, y, *_ in e.get_points()]))
    return loops


def test_points_to_pattern_writes_everything(tmp_path: Path, capsys, write_ply, make_cap) -> None:
    model = tmp_path / "MODEL"
    model.mkdir()
    # base-plate frame: the part's surface stands 100 mm above the plate, whose dots (z = 0) are
    # measured too and must be left out
    cap = make_cap() + [0.0, 0.0, 100.0]
    ring = np.array([[300 * np.cos(t), 300 * np.sin(t), 0.01 * np.sin(5 * t)] for t in np.linspace(0, 6.2, 40)])
    write_ply(model / "points.ply", np.vstack([cap, ring]))
    out = tmp_path / "out"
    rc = main(["flatten", str(model), "-o", str(out / "p.dxf"), "--report", str(out / "r.json"),
               "--map", str(out / "m.png"), "--flat-mesh", str(out / "f.obj"), "--grid", "24x20",
               "--stretch-limit", "0.1%", "--max-darts", "0"])      # report where exceeded, no darts
    assert rc == 0
    printed = capsys.readouterr().out
    assert "initial" in printed and "stretch limit 0.1 % exceeded" in printed
    doc = ezdxf.readfile(out / "p.dxf")
    assert doc.header["$INSUNITS"] == 4
    loops = _cut_loops(doc)
    assert len(loops) == 1
    marks = [e for e in doc.modelspace() if e.dxf.layer == "MARK"]
    assert len(marks) >= 3                                      # iso lines + the grain arrow
    rep = json.loads((out / "r.json").read_text())
    assert rep["kind"] == "grid" and rep["grid"] == [24, 20]
    assert rep["plate_points_dropped"] == 40
    assert rep["surface_fit"]["rms_mm"] < 0.05 and rep["surface_fit"]["data_vertices"] == len(cap)
    assert set(rep["definitions"]) >= {"distance_deformation_pct", "angular_distortion_pct", "total_error"}
    assert rep["iterations"][0]["iteration"] == 0 and rep["flipped_triangles"] == 0
    assert rep["stretch"]["exceeded"] and rep["stretch"]["worst"][0]["at_3d_mm"]
    # the flat mesh re-measures to the reported distortion: its edges against the 3D grid of the
    # surface fitted to the part's points (the plate ring left out), node by node
    flat = trimesh.load(out / "f.obj", process=False)
    assert len(flat.vertices) == 24 * 20 and np.all(flat.vertices[:, 2] == 0)
    grid, _, _ = fit_bspline(cap).sample_grid(24, 20)
    strain = edge_strain_pct(grid.vertices, flat.vertices, flat.faces)
    assert rep["final"]["dist_mean"] == pytest.approx(strain.mean(), rel=1e-3, abs=1e-4)
    assert rep["final"]["dist_max"] == pytest.approx(strain.max(), rel=1e-3, abs=1e-4)
    assert abs(_perimeter(loops[0]) - rep["outline_length_mm"]) < 0.05 * 4
    img = Image.open(out / "m.png")
    assert img.format == "PNG" and min(img.size) > 100


def test_mesh_pattern_boundary_matches_flat_mesh(tmp_path: Path) -> None:
    args = (np.radians(30), 200.0, 400.0, np.pi / 3, 30, 20)
    g = cone_patch(*args)
    write_mesh(tmp_path / "cone.ply", g.vertices, g.faces())
    rc = main(["flatten", str(tmp_path / "cone.ply"), "-o", str(tmp_path / "c.dxf"),
               "--flat-mesh", str(tmp_path / "c.obj"), "--report", str(tmp_path / "c.json")])
    assert rc == 0
    flat = trimesh.load(tmp_path / "c.obj", process=False)
    assert len(flat.vertices) == len(g.vertices)                # same vertex order and count
    v2 = np.asarray(flat.vertices)[:, :2]
    v3 = np.asarray(trimesh.load(tmp_path / "cone.ply", process=False).vertices)   # as stored (float32)
    e = np.sort(g.faces()[:, [0, 1]], 1)
    assert np.allclose(np.linalg.norm(v2[e[:, 0]] - v2[e[:, 1]], axis=1),
                       np.linalg.norm(v3[e[:, 0]] - v3[e[:, 1]], axis=1), rtol=1e-6)
    b = check_disk(g.vertices, g.faces())
    flat_perimeter = _perimeter(v2[b])
    loops = _cut_loops(ezdxf.readfile(tmp_path / "c.dxf"))
    assert len(loops) == 1
    assert abs(_perimeter(loops[0]) - flat_perimeter) < 1e-3 * flat_perimeter
    # the simplified CUT loop stays within the 0.01 mm tolerance of every flat boundary vertex
    ring = shapely.LinearRing(loops[0])
    assert max(ring.distance(shapely.Point(p)) for p in v2[b]) <= 0.01 + 1e-9
    assert len(loops[0]) < len(b)                               # collinear generator points dropped
    # analytic sector perimeter: two generators + the two developed arcs
    psi = np.pi / 3 * np.sin(np.radians(30))
    analytic = 2 * 200.0 + psi * (200.0 + 400.0)
    assert abs(flat_perimeter - analytic) < 0.1                 # mm (chords vs arcs)
    rep = json.loads((tmp_path / "c.json").read_text())
    assert rep["final"]["dist_max"] < 1e-4                      # % -> 1e-6 relative


@pytest.mark.parametrize("case", ["closed", "few_points", "missing", "two_pieces", "plate_only", "nan", "garbage"])
def test_bad_input_is_one_line_error_and_nothing_written(tmp_path: Path, capsys, case: str, write_ply) -> None:
    src = tmp_path / "in.ply"
    if case == "closed":
        s = trimesh.creation.icosphere(2, 100.0)
        write_mesh(src, s.vertices, s.faces)
    elif case == "few_points":
        write_ply(src, np.random.default_rng(0).normal(size=(6, 3)) + [0, 0, 100.0])
    elif case == "nan":
        pts = np.random.default_rng(0).uniform(0, 300, (200, 3))
        pts[17, 1] = np.nan
        write_ply(src, pts)
    elif case == "garbage":
        src.write_text("ply\nnot really\n")
    elif case == "plate_only":
        pts = np.random.default_rng(0).uniform(-300, 300, (200, 3)) * [1, 1, 0]
        write_ply(src, pts)
    elif case == "two_pieces":
        g = cone_patch(0.5, 100.0, 200.0, 1.0, 6, 6)
        v, f = g.vertices, g.faces()
        write_mesh(src, np.vstack([v, v + 1000.0]), np.vstack([f, f + len(v)]))
    out = tmp_path / "p.dxf"
    out.write_text("previous pattern")                          # an existing result must survive
    rc = main(["flatten", str(src), "-o", str(out), "--report", str(tmp_path / "r.json")])
    err = capsys.readouterr().err.strip()
    assert rc != 0
    assert len(err.splitlines()) == 1 and "error" in err
    assert {"closed": "closed surface", "few_points": "too few points", "missing": "no such file",
            "two_pieces": "separate pieces", "plate_only": "base-plate dots",
            "nan": "non-finite coordinates, first vertex 17", "garbage": "cannot read geometry"}[case] in err
    assert out.read_text() == "previous pattern"
    assert not (tmp_path / "r.json").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".part")]


def test_bad_options_are_refused(tmp_path: Path, capsys, write_ply, make_cap) -> None:
    write_ply(tmp_path / "pts.ply", make_cap(400) + [0, 0, 50.0])
    assert main(["flatten", str(tmp_path / "pts.ply"), "-o", str(tmp_path / "p.dxf"), "--grid", "40by40"]) != 0
    assert "--grid" in capsys.readouterr().err
    assert main(["flatten", str(tmp_path / "pts.ply"), "-o", str(tmp_path / "p.svg")]) != 0
    assert ".dxf" in capsys.readouterr().err
    assert main(["flatten", str(tmp_path / "missing.ply"), "-o", str(tmp_path / "p.dxf"),
                 "--stretch-limit", "lots"]) != 0         # the option is refused before the input is read
    assert "--stretch-limit" in capsys.readouterr().err


def test_model_command_writes_mesh_and_grid(tmp_path: Path, capsys, write_ply, make_cap) -> None:
    plate = [[500.0, 500.0, 0.0], [510.0, 500.0, 0.0], [500.0, 510.0, 0.02]]
    write_ply(tmp_path / "points.ply", np.vstack([make_cap(900) + [0, 0, 80.0], plate]))
    rc = main(["model", str(tmp_path), "-o", str(tmp_path / "surf.stl"), "--grid", "12x10",
               "--grid-out", str(tmp_path / "grid.obj")])
    assert rc == 0
    surf = trimesh.load(tmp_path / "surf.stl")
    assert len(surf.faces) > 1000
    grid = trimesh.load(tmp_path / "grid.obj", process=False)
    assert len(grid.vertices) == 120 and len(grid.faces) == 2 * 11 * 9
    info = json.loads(capsys.readouterr().out)
    assert info["plate_points_dropped"] == 3 and info["fit_rms_mm"] < 0.05


def test_mesh_with_grid_is_refitted_and_developed_strip_by_strip(tmp_path: Path) -> None:
    from cellctl.flatten.shapes import saddle_patch

    g = saddle_patch(400.0, 1000.0, 15, 12)
    write_mesh(tmp_path / "saddle.obj", g.vertices + [0, 0, 50.0], g.faces())
    rc = main(["flatten", str(tmp_path / "saddle.obj"), "-o", str(tmp_path / "s.dxf"), "--grid", "30x30",
               "--report", str(tmp_path / "s.json"), "--flat-mesh", str(tmp_path / "s.obj")])
    assert rc == 0
    rep = json.loads((tmp_path / "s.json").read_text())
    assert rep["kind"] == "grid" and rep["start"] == "strip development" and rep["vertices"] == 900
    assert rep["surface_fit"]["max_residual_mm"] < 0.05          # a quadratic: the cubic spline holds it
    assert rep["final"]["dist_max"] < rep["iterations"][0]["dist_max"]
    # the cut outline is the input mesh's own boundary (a 400 mm square on the saddle), mapped flat
    loops = _cut_loops(ezdxf.readfile(tmp_path / "s.dxf"))
    b = check_disk(g.vertices, g.faces())
    length3d = _perimeter(g.vertices[b])
    assert abs(_perimeter(loops[0]) - length3d) < 0.01 * length3d


def test_stl_input_is_welded_before_flattening(tmp_path: Path) -> None:
    g = cone_patch(np.radians(30), 200.0, 300.0, 1.0, 12, 8)
    write_mesh(tmp_path / "cone.stl", g.vertices, g.faces())
    rc = main(["flatten", str(tmp_path / "cone.stl"), "-o", str(tmp_path / "c.dxf"), "--report", str(tmp_path / "c.json")])
    assert rc == 0
    rep = json.loads((tmp_path / "c.json").read_text())
    assert rep["vertices"] == 12 * 8 and rep["final"]["dist_max"] < 1e-3


def test_command_modules_import_light_and_agree_with_the_stage() -> None:
    import subprocess
    import sys

    from cellctl.commands import flatten as cmd
    from cellctl.flatten import grid_mesh

    assert cmd.DEFAULT_ANGLE_WEIGHT == grid_mesh.DEFAULT_ANGLE_WEIGHT
    assert cmd.DEFAULT_CURVE_WEIGHT == grid_mesh.DEFAULT_CURVE_WEIGHT
    # building the CLI parser must not drag the stage's heavy libraries in
    code = ("import sys, cellctl.commands.flatten, cellctl.commands.model; "
            "print(any(m in sys.modules for m in ('scipy', 'trimesh', 'ezdxf')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
