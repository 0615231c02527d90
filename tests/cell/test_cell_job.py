"""The job folder, its parameters and the stage graph's staleness (cellctl.cell)."""

from __future__ import annotations

import hashlib
import json
import threading
import tomllib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from cellctl.cell import STAGES, ParamError, RunCancelled, create_job, open_job
from cellctl.errors import CellError, ConfigError

from .conftest import TABLE, cellctl, hashes, states


def sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_job_new_copies_frames_with_exif_profile_and_material(tmp_path: Path) -> None:
    src = tmp_path / "src"
    (src / "calibration").mkdir(parents=True)
    rng = np.random.default_rng(1)
    for i in range(3):
        im = Image.fromarray(rng.integers(0, 255, (60, 80, 3), dtype=np.uint8))
        exif = Image.Exif()
        exif[0x920A] = 35.0 + i             # FocalLength, mm
        im.save(src / f"v{i}.jpg", exif=exif)
    Image.fromarray(np.zeros((60, 80), np.uint8)).save(src / "calibration" / "c0.png")
    (src / "notes.txt").write_text("not a frame")
    out = cellctl("job", "new", tmp_path / "job", "--frames", src, "--machine", TABLE)
    assert "3 frames" in out.stdout
    job = tmp_path / "job"
    for i in range(3):
        assert sha(job / "frames" / f"v{i}.jpg") == sha(src / f"v{i}.jpg")   # byte copy: EXIF kept
    assert sha(job / "frames" / "calibration" / "c0.png") == sha(src / "calibration" / "c0.png")
    assert not (job / "frames" / "notes.txt").exists()
    index = json.loads((job / "frames.json").read_text())
    assert [index["views"][f"v{i}.jpg"]["exif_focal_mm"] for i in range(3)] == [35.0, 36.0, 37.0]
    assert index["views"]["v1.jpg"]["sha256"] == sha(src / "v1.jpg")
    assert (job / "machine.toml").read_bytes() == TABLE.read_bytes()
    doc = tomllib.loads((job / "job.toml").read_text())
    prof = tomllib.loads(TABLE.read_text())["material"]
    assert doc["material"] == {"kerf": prof["kerf"], "stretch_limit": prof["stretch_limit"],
                               "sheet_width": prof["sheet"][0], "sheet_height": prof["sheet"][1],
                               "sheet_origin_x": prof["sheet_origin"][0], "sheet_origin_y": prof["sheet_origin"][1]}
    j = open_job(job)
    for stage in STAGES:   # every parameter written out with its default
        written = {**doc["stages"][stage], **{k: v for k, v in doc["material"].items()}}
        for spec in j.param_specs(stage):
            assert spec.name in written, f"{stage}.{spec.name} not in job.toml"
    from cellctl.commands.flatten import DEFAULT_POINTS_GRID

    assert doc["stages"]["flatten"]["grid"] == "x".join(map(str, DEFAULT_POINTS_GRID))
    assert [f.name for f in j.frames()] == ["v0.jpg", "v1.jpg", "v2.jpg"]
    assert all(s.state == "never" for s in j.status())
    bad = cellctl("job", "new", job, "--frames", src, check=False)
    assert bad.returncode != 0 and "already a job folder" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_set_param_parses_validates_and_writes(tmp_path: Path) -> None:
    src = tmp_path / "src"
    src.mkdir()
    job = create_job(tmp_path / "job", frames=src)
    assert job.set_param("cam", "kerf", "0.25") == 0.25
    assert tomllib.loads((job.root / "job.toml").read_text())["material"]["kerf"] == 0.25
    assert job.params("cam")["kerf"] == 0.25
    assert job.set_param("calibrate", "reject", "no") is False
    assert open_job(job.root).params("calibrate")["reject"] is False
    for stage, name, raw, why in [("cam", "kerf", "-1", "below the minimum"), ("cam", "kerf", "wide", "not a number"),
                                  ("model", "smooth", "cubic", "not one of"), ("flatten", "grid", "40", "NxM"),
                                  ("cam", "nope", "1", "no such parameter"), ("mill", "x", "1", "no such stage"),
                                  ("reconstruct", "min_views", "2.5", "whole number")]:
        with pytest.raises(ParamError, match=why) as info:
            job.set_param(stage, name, raw)
        assert (info.value.stage, info.value.name) == (stage, name)
    assert job.params("cam")["kerf"] == 0.25          # a refused value changes nothing
    with pytest.raises(CellError, match="not a cellctl job folder"):
        open_job(tmp_path / "src")


def test_kerf_reruns_cam_and_cut_only_threshold_from_reconstruct(job: Path) -> None:
    j = open_job(job)
    assert states(job) == {**{s: "fresh" for s in STAGES[:-1]}, "cut": "never"}
    before = hashes(job)
    j.set_param("cam", "kerf", "0.4")
    assert states(job) == {**{s: "fresh" for s in STAGES[:5]}, "cam": "stale", "cut": "never"}
    ran: list[str] = []
    j.run(until="cam", progress=lambda ev: ran.append(ev.stage) if ev.message == "started" else None)
    assert ran == ["cam"]
    after = hashes(job)
    assert before["cam/pattern.nc"] != after["cam/pattern.nc"]
    assert all(before[k] == after[k] for k in before if not k.startswith("cam/"))
    assert json.loads((job / "cam" / "cam.json").read_text())["kerf_mm"] == 0.4
    j.set_param("reconstruct", "dot_min_contrast", "18")
    st = states(job)
    assert [st[s] for s in STAGES] == ["fresh", "fresh", "stale", "stale", "stale", "stale", "never"]
    j.set_param("reconstruct", "dot_min_contrast", "20")
    assert states(job)["reconstruct"] == "fresh"       # back to the recorded parameters: fresh again
    j.exclude_frame("view_001.png")
    st = states(job)
    assert st["calibrate"] == "stale" and st["reconstruct"] == "stale"
    assert [f.excluded for f in j.frames()] == [f.name == "view_001.png" for f in j.frames()]
    with pytest.raises(ConfigError, match="no frame"):
        j.exclude_frame("view_999.png")


@pytest.mark.slow
def test_progress_streams_table2_rows_and_ba_iterations(job: Path) -> None:
    j = open_job(job)
    events = []
    j.run(until="flatten", force=["reconstruct", "flatten"], progress=events.append)
    ba = [e.data for e in events if e.stage == "reconstruct" and "ba_iteration" in e.data]
    assert ba and all(isinstance(d["cost"], float) and d["ba_iteration"] >= 1 for d in ba)
    rows = [e.data for e in events if e.stage == "flatten" and "iteration" in e.data]
    table2 = json.loads((job / "flatten" / "flatten.json").read_text())["iterations"][1:]
    assert [r["iteration"] for r in rows] == [r["iteration"] for r in table2]
    for got, want in zip(rows, table2):
        assert got["distance_mean"] == pytest.approx(want["dist_mean"])
        assert got["angle_max"] == pytest.approx(want["angle_max"])
        assert got["total"] == pytest.approx(want["total"])
    frames = j.frames()
    det = json.loads((job / "reconstruct" / "detections.json").read_text())["frames"]
    assert [f.dots for f in frames] == [len(d["dots"]) for d in det]
    assert all(f.view_error_px is not None and f.view_error_px < 1.0 for f in frames)


@pytest.mark.slow
def test_cancel_leaves_the_job_as_before(job: Path) -> None:
    j = open_job(job)
    before_man = (job / "manifest.json").read_text()
    before = hashes(job)
    cancel = threading.Event()

    def on(ev) -> None:  # type: ignore[no-untyped-def]
        if ev.stage == "reconstruct" and "ba_iteration" in ev.data:
            cancel.set()

    with pytest.raises(RunCancelled):
        j.run(force=["reconstruct"], progress=on, cancel=cancel)
    assert (job / "manifest.json").read_text() == before_man
    assert hashes(job) == before
    assert all(json.loads((job / "manifest.json").read_text())["stages"][s]["ok"]["outputs"] for s in STAGES[:-1])
    assert not any((job / ".staging").iterdir())
    assert states(job)["reconstruct"] == "fresh"


@pytest.mark.slow
def test_from_reruns_downstream_and_force_just_the_stage(job: Path) -> None:
    j = open_job(job)
    started: list[str] = []
    j.run(until="cam", from_="flatten", progress=lambda ev: started.append(ev.stage) if ev.message == "started" else None)
    assert started == ["flatten", "cam"]
    started.clear()
    j.run(until="cam", force=["model"], progress=lambda ev: started.append(ev.stage) if ev.message == "started" else None)
    assert started == ["model"]                    # flatten reads the model's surface, which came out the same
    assert all(s.state == "fresh" for s in j.status()[:-1])


def surface_nodes(surface_json: Path, n_u: int, n_v: int) -> np.ndarray:
    """The grid nodes (n_u * n_v, 3) mm of the model stage's surface.json, evaluated here with
    scipy's BSpline from the file's knots and coefficients (not with cellctl's code)."""
    from scipy.interpolate import BSpline

    doc = json.loads(surface_json.read_text())
    b, fr = doc["bspline"], doc["frame"]
    tu, tv, coef = np.asarray(b["tu"]), np.asarray(b["tv"]), np.asarray(b["coef"])
    u0, u1, v0, v1 = b["extent"] or (tu[0], tu[-1], tv[0], tv[-1])
    u, v = np.linspace(u0, u1, n_u), np.linspace(v0, v1, n_v)
    h = BSpline(tv, BSpline(tu, coef, 3)(u).T, 3)(v).T                   # (n_u, n_v)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    uvh = np.stack([uu, vv, h], -1).reshape(-1, 3)
    return uvh @ np.asarray(fr["axes"]) + np.asarray(fr["origin"])


def pattern_strain_pct(job: Path, surface_json: Path) -> float:
    """Largest edge-length change (%) from the 3D grid of ``surface_json`` to the flatten stage's flat mesh."""
    import trimesh

    n_u, n_v = map(int, open_job(job).params("flatten")["grid"].split("x"))
    flat = trimesh.load(job / "flatten" / "flat.obj", process=False)
    v3, v2, f = surface_nodes(surface_json, n_u, n_v), np.asarray(flat.vertices), np.asarray(flat.faces)
    e = np.unique(np.sort(np.vstack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1), axis=0)
    e = e[e.max(1) < len(v3)]          # darts add copies of the nodes along their cuts after the grid's own
    assert len(e) > 0.9 * 3 * n_u * n_v
    l3 = np.linalg.norm(v3[e[:, 0]] - v3[e[:, 1]], axis=1)
    l2 = np.linalg.norm(v2[e[:, 0], :2] - v2[e[:, 1], :2], axis=1)
    return float((np.abs(l2 - l3) / l3).max() * 100)


def outline_points(surface_json: Path) -> np.ndarray:
    """The surface model's outline points (k, 3) mm (base-plate frame), evaluated with scipy."""
    from scipy.interpolate import BSpline

    doc = json.loads(surface_json.read_text())
    b, fr = doc["bspline"], doc["frame"]
    uv = np.asarray(doc["outline_uv"])
    cu = BSpline(np.asarray(b["tu"]), np.asarray(b["coef"]), 3)(uv[:, 0])          # (k, Kv)
    h = np.array([BSpline(np.asarray(b["tv"]), c, 3)(v) for c, v in zip(cu, uv[:, 1])])
    return np.column_stack([uv, h]) @ np.asarray(fr["axes"]) + np.asarray(fr["origin"])


@pytest.mark.slow
def test_a_model_parameter_reaches_the_pattern(job: Path, tmp_path: Path) -> None:
    """flatten develops the model stage's surface: a model parameter makes flatten stale, and the
    pattern that comes out is the development of the new surface (re-measured edge lengths)."""
    j = open_job(job)
    old_surface, old_pattern = tmp_path / "surface.json", (job / "flatten" / "pattern.dxf").read_bytes()
    old_surface.write_bytes((job / "model" / "surface.json").read_bytes())
    report = json.loads((job / "flatten" / "flatten.json").read_text())
    assert pattern_strain_pct(job, old_surface) <= report["final"]["dist_max"] + 1e-6
    # the saddle is 50..130 mm high: points below 80 mm leave the model, the surface ends there
    j.set_param("model", "min_height", "80")
    st = states(job)
    assert (st["model"], st["flatten"], st["cam"]) == ("stale", "stale", "stale")
    j.run(until="flatten")
    new_surface = job / "model" / "surface.json"
    assert new_surface.read_bytes() != old_surface.read_bytes()
    assert (job / "flatten" / "pattern.dxf").read_bytes() != old_pattern
    new_report = json.loads((job / "flatten" / "flatten.json").read_text())
    assert pattern_strain_pct(job, new_surface) <= new_report["final"]["dist_max"] + 1e-6
    assert pattern_strain_pct(job, old_surface) > 5.0             # not the old surface's development
    # the new surface ends where the points do, at z = 80 mm; the old one reached down to the rim
    assert outline_points(old_surface)[:, 2].min() < 60.0
    assert outline_points(new_surface)[:, 2].min() >= 79.5


@pytest.mark.slow
def test_the_parts_outline_is_the_cut_outline(job: Path) -> None:
    """JOB/outline.json (``cellctl job new --outline``): the model's surface is continued to the
    part's outline, which becomes the pattern's."""
    from simulators.camera.scenes import make_scene
    from simulators.camera.truth_geometry import outline

    j = open_job(job)
    before = json.loads((job / "flatten" / "flatten.json").read_text())
    measured = {s.name: s.figures for s in j.status()}["flatten"]
    assert measured["outline"] == "measured dots"
    assert measured["true_rim_gap_max_mm"] > 3.0 and measured["part_covered_pct"] < 99.0
    rim = outline(make_scene("saddle"), 200)
    (job / "outline.json").write_text(json.dumps({"outline": rim.tolist()}))
    st = states(job)
    assert (st["reconstruct"], st["model"], st["flatten"]) == ("fresh", "stale", "stale")
    j.run(until="flatten")
    fig = {s.name: s.figures for s in j.status()}
    assert fig["model"]["outline"].startswith("given") and fig["flatten"]["outline"] == "given"
    assert fig["flatten"]["outline_beyond_dots_max_mm"] > 1.0           # the dots stop short of the rim
    # reach against the simulated part's true rim: short of it from the dots alone, on it with the outline
    assert before["size_mm"] and fig["flatten"]["true_rim_gap_max_mm"] < 0.01
    assert fig["flatten"]["part_covered_pct"] > 99.99
    on_part = outline_points(job / "model" / "surface.json")
    assert np.abs(on_part[:, :2] - rim).max() < 1e-3                   # the outline lies over the rim
    after = json.loads((job / "flatten" / "flatten.json").read_text())
    assert all(a > b for a, b in zip(after["size_mm"], before["size_mm"]))
    (job / "outline.json").unlink()
    assert states(job)["model"] == "stale"


def test_a_bad_outline_is_refused_before_the_job_is_made(tmp_path: Path) -> None:
    src = tmp_path / "src"
    src.mkdir()
    Image.fromarray(np.zeros((40, 60), np.uint8)).save(src / "a.png")
    (tmp_path / "line.json").write_text("[[0, 0], [1, 1]]")
    with pytest.raises(ConfigError, match="outline"):
        create_job(tmp_path / "job", frames=src, outline=tmp_path / "line.json")
    assert not (tmp_path / "job").exists()
    square = [[-10, -10], [10, -10], [10, 10], [-10, 10]]
    (tmp_path / "square.csv").write_text("\n".join(f"{x},{y}" for x, y in square) + "\n")
    job = create_job(tmp_path / "job", frames=src, outline=tmp_path / "square.csv")
    assert json.loads((job.root / "outline.json").read_text())["outline"] == square


def test_placement_turns_a_long_pattern_to_fit(tmp_path: Path) -> None:
    import ezdxf
    from ezdxf import bbox

    from cellctl.cell.steps.cam import _place

    doc = ezdxf.new()
    doc.modelspace().add_lwpolyline([(10, 20), (410, 20), (410, 120), (10, 120)], close=True)
    doc.saveas(tmp_path / "a.dxf")
    # turned 90 degrees about the origin the box [10, 410] x [20, 120] becomes [-120, -20] x [10, 410]
    _place(tmp_path / "a.dxf", tmp_path / "b.dxf", True, (120 + 5, -10 + 7))
    ext = bbox.extents(ezdxf.readfile(tmp_path / "b.dxf").modelspace())
    assert tuple(round(v, 6) for v in ext.extmin)[:2] == (5.0, 7.0)
    assert tuple(round(v, 6) for v in ext.extmax)[:2] == (105.0, 407.0)
