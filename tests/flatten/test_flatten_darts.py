"""Darts under a stretch limit (issue 12): cut where the sheet cannot stretch enough.

The strain after cutting is recomputed here from the written flat mesh and the 3D surface: every flat
vertex is a copy of a 3D vertex (the cut doubles the dart's vertices), so each flat edge has a 3D
length to compare with. Seam ticks are checked to pair up across each dart in the DXF.
"""

from __future__ import annotations

import json
from pathlib import Path

import ezdxf
import numpy as np
import pytest
import shapely
import trimesh

from cellctl.cli import main
from cellctl.flatten.darts import cut_mesh
from cellctl.flatten.meshio import write_mesh
from cellctl.flatten.shapes import spherical_cap
from cellctl.flatten.topology import check_disk


def _flat_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    m = trimesh.load(str(path), process=False)
    return np.asarray(m.vertices)[:, :2], np.asarray(m.faces)


def test_cut_mesh_doubles_the_path_and_stays_a_disk() -> None:
    v, f = spherical_cap(1000.0, np.radians(60), 6)
    b = check_disk(v, f)
    # a path of mesh edges from a boundary vertex towards the pole (vertex 0)
    start = int(b[0])
    path = [start]
    adj = {i: set() for i in range(len(v))}
    for a, c in np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]):
        adj[int(a)].add(int(c))
        adj[int(c)].add(int(a))
    while path[-1] != 0 and len(path) < 4:
        path.append(min(adj[path[-1]] - set(b.tolist()) - set(path), key=lambda q: np.linalg.norm(v[q])))
    vc, fc, origin = cut_mesh(v, f, [path])
    assert len(vc) == len(v) + len(path) - 1                  # every path vertex but the tip doubled
    assert np.array_equal(vc[origin], vc)                     # copies sit where their originals are
    bc = check_disk(vc, fc)                                   # still one piece with one boundary loop
    assert len(bc) == len(b) + 2 * (len(path) - 1)            # the boundary runs in and out along the cut


@pytest.mark.slow
def test_60deg_cap_gets_darts_under_a_2pct_limit(tmp_path: Path) -> None:
    v, f = spherical_cap(1000.0, np.radians(60), 12)          # rim 30 deg from the pole, R = 1 m
    src = tmp_path / "cap.obj"
    write_mesh(src, v, f)
    out = tmp_path / "cap.dxf"
    flat_obj = tmp_path / "flat.obj"
    rep_path = tmp_path / "flatten.json"
    assert main(["flatten", str(src), "-o", str(out), "--report", str(rep_path), "--flat-mesh", str(flat_obj),
                 "--stretch-limit", "2%"]) == 0
    rep = json.loads(rep_path.read_text())
    d = rep["darts"]
    assert d["before"]["dist_max_pct"] > 2.0                  # the uncut cap cannot be laid within 2 %
    assert d["cuts"] and all(c["kind"] == "dart" for c in d["cuts"])
    assert d["total_cut_length_mm"] == pytest.approx(sum(c["length_mm"] for c in d["cuts"]))
    # re-measure the written flat mesh against the 3D cap: the cut mesh's vertices are copies of the cap's
    flat, faces = _flat_obj(flat_obj)
    assert len(flat) == d["after"]["vertices"] > len(v)
    origin = np.full(len(flat), -1)
    origin[:len(v)] = np.arange(len(v))
    for c in d["cuts"]:                                        # the copies follow the originals, dart by dart
        for p in c["path_vertices"][:-1]:
            origin[np.flatnonzero(origin < 0)[0]] = p
    e = np.unique(np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), 1), axis=0)
    l3 = np.linalg.norm(v[origin[e[:, 0]]] - v[origin[e[:, 1]]], axis=1)
    l2 = np.linalg.norm(flat[e[:, 0]] - flat[e[:, 1]], axis=1)
    strain = np.abs(l2 / l3 - 1) * 100
    assert strain.max() < 2.0 and d["within_limit"]
    assert strain.max() == pytest.approx(d["after"]["dist_max_pct"], rel=1e-3)
    # the DXF: one closed outline with the darts as notches, seam ticks in pairs on MARK
    doc = ezdxf.readfile(out)
    cut = [e for e in doc.modelspace().query("LWPOLYLINE") if e.dxf.layer == "CUT"]
    ticks = [np.array([p[:2] for p in e.get_points()]) for e in doc.modelspace().query("LWPOLYLINE")
             if e.dxf.layer == "MARK" and len(e) == 2]
    assert len(cut) == 1 and cut[0].closed
    assert len(ticks) >= 2 * len(d["cuts"]) and len(ticks) % 2 == 0
    ring = shapely.LinearRing([p[:2] for p in cut[0].get_points()])
    # ticks sit on the cut edge (within the outline's 0.01 mm simplification tolerance)
    assert max(ring.distance(shapely.Point(t.mean(0))) for t in ticks) <= 0.01 + 1e-9


def test_stretch_limit_from_the_machine_profile(tmp_path: Path) -> None:
    v, f = spherical_cap(1000.0, np.radians(40), 5)
    src = tmp_path / "cap.obj"
    write_mesh(src, v, f)
    prof = tmp_path / "machine.toml"
    prof.write_text('[material]\nstretch_limit = "0.5%"\n')
    rep = tmp_path / "r.json"
    assert main(["flatten", str(src), "-o", str(tmp_path / "p.dxf"), "--report", str(rep),
                 "--machine", str(prof), "--max-darts", "0"]) == 0
    st = json.loads(rep.read_text())["stretch"]
    assert st["limit_pct"] == pytest.approx(0.5) and "darts" not in json.loads(rep.read_text())


@pytest.mark.slow
def test_hemisphere_splits_into_pieces_under_a_2pct_limit(tmp_path: Path, mesh_dir: Path) -> None:
    src = mesh_dir / "bff_hemisphere.obj"
    out, flat_obj, rep_path = tmp_path / "h.dxf", tmp_path / "h.obj", tmp_path / "h.json"
    # the mesh is a unit-diameter hemisphere: a finer outline tolerance than the default 0.01
    assert main(["flatten", str(src), "-o", str(out), "--report", str(rep_path), "--flat-mesh", str(flat_obj),
                 "--stretch-limit", "2%", "--tolerance", "1e-5"]) == 0
    d = json.loads(rep_path.read_text())["darts"]
    assert d["before"]["dist_max_pct"] > 40                   # a hemisphere: far beyond any sheet's stretch
    assert d["pieces"] > 1 and all(c["kind"] == "seam" for c in d["cuts"])
    # re-measure every piece from the flat mesh against the 3D hemisphere
    m = trimesh.load(str(src), process=False)
    v3 = np.asarray(m.vertices)
    origin = np.concatenate([np.asarray(p) for p in d["piece_vertices"]])
    flat, faces = _flat_obj(flat_obj)
    assert len(flat) == len(origin)
    e = np.unique(np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), 1), axis=0)
    l3 = np.linalg.norm(v3[origin[e[:, 0]]] - v3[origin[e[:, 1]]], axis=1)
    l2 = np.linalg.norm(flat[e[:, 0]] - flat[e[:, 1]], axis=1)
    assert np.abs(l2 / l3 - 1).max() < 0.02 and d["within_limit"]
    # every 3D triangle is in exactly one piece
    assert len(faces) == len(m.faces)
    # the DXF: one closed CUT loop per piece; seam ticks on MARK, each on a piece's edge, in pairs
    doc = ezdxf.readfile(out)
    loops = [shapely.LinearRing([p[:2] for p in e.get_points()]) for e in doc.modelspace().query("LWPOLYLINE")
             if e.dxf.layer == "CUT"]
    assert len(loops) == d["pieces"]
    ticks = [np.array([p[:2] for p in e.get_points()]) for e in doc.modelspace().query("LWPOLYLINE")
             if e.dxf.layer == "MARK" and len(e) == 2]
    assert len(ticks) >= 2 * len(d["cuts"]) and len(ticks) % 2 == 0
    for t in ticks:                                           # within the outline simplification tolerance
        assert min(r.distance(shapely.Point(t.mean(0))) for r in loops) <= 1e-5 + 1e-9


def test_bad_material_stretch_limit_is_one_line(tmp_path: Path, capsys) -> None:
    v, f = spherical_cap(1000.0, np.radians(40), 3)
    write_mesh(tmp_path / "cap.obj", v, f)
    prof = tmp_path / "machine.toml"
    prof.write_text('[material]\nstretch_limit = "lots"\n')
    rc = main(["flatten", str(tmp_path / "cap.obj"), "-o", str(tmp_path / "p.dxf"), "--machine", str(prof)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and not (tmp_path / "p.dxf").exists()
    assert len(err) == 1 and "stretch_limit" in err[0] and "machine.toml" in err[0]
