"""End to end on rendered frames: `cellctl sim camera` output through `cellctl reconstruct`.

Frames are kept small (8-10 views, reduced resolution) so the file runs in well under a minute;
the full 24-view 3072x2048 run is bench/recon_scene.py.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from cellctl.cli import main
from cellctl.photogrammetry.camera_model import CameraModel, save_camera
from cellctl.photogrammetry.report import read_ply_points

RES = (1280, 854)


def render(root: Path, scene: str, views: int, spurious: float = 0.0, seed: int = 0) -> Path:
    from simulators.camera.simulator import SimSettings, simulate

    out = root / f"{scene}_{views}_{spurious}_{seed}"
    truth = simulate(out, SimSettings(scene=scene, views=views, seed=seed, spurious=spurious, resolution=RES,
                                      calib_views=0))
    save_camera(CameraModel(np.array(truth["K"]), np.array(truth["dist"]), tuple(truth["image_size"])),
                out / "camera.json")
    return out


def run_reconstruct(frames: Path, model: Path, *extra: str) -> tuple[int, dict | None]:
    code = main(["reconstruct", str(frames), "--camera", str(frames / "camera.json"), "-o", str(model), *extra])
    rep = model / "report.json"
    return code, json.loads(rep.read_text()) if rep.exists() else None


def true_errors(frames: Path, model: Path, tol_mm: float = 3.0) -> dict:
    """The reconstruction against the simulator's ground truth, from the artefacts alone: ``points.ply``
    (read by trimesh, not our reader) and ``truth.json`` (the true dot centres, base-plate frame, mm,
    and the dot ids each view saw). Each reconstructed point is paired with its nearest true dot within
    ``tol_mm``, a dot at most once (nearest first); the rest are unmatched. Returns counts and the
    3-D errors (mm) and per-axis |error| (N, 3) of the pairs."""
    truth = json.loads((frames / "truth.json").read_text())
    dots = np.asarray(truth["dots"], float).reshape(-1, 3)
    seen = np.zeros(len(dots), int)
    for view in truth["views"]:
        seen[np.asarray(view["dots"]["ids"], int)] += 1
    pts = np.asarray(trimesh.load(model / "points.ply").vertices, float)
    d, nearest = cKDTree(dots).query(pts)
    taken: set[int] = set()
    pairs = []
    for k in np.argsort(d):
        if d[k] <= tol_mm and int(nearest[k]) not in taken:
            taken.add(int(nearest[k]))
            pairs.append((k, int(nearest[k])))
    e = np.array([pts[k] - dots[j] for k, j in pairs]).reshape(-1, 3)
    return {"points": len(pts), "matched": len(pairs), "unmatched": len(pts) - len(pairs),
            "seen2": int((seen >= 2).sum()), "missing": int(sum(1 for j in np.flatnonzero(seen >= 2) if j not in taken)),
            "err3": np.linalg.norm(e, axis=1), "abs": np.abs(e)}


@pytest.fixture(scope="module")
def frames(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("recon_frames")
    return {
        "saddle": render(root, "saddle", 10),
        "saddle_spurious": render(root, "saddle", 10, spurious=0.1),
        "cylinder": render(root, "cylinder", 8, seed=3),
        "sculpture": render(root, "sculpture", 8, seed=4),
    }


@pytest.fixture(scope="module")
def saddle_report(frames, tmp_path_factory) -> tuple[Path, dict]:
    model = tmp_path_factory.mktemp("saddle_model")
    code, rep = run_reconstruct(frames["saddle"], model)
    assert code == 0
    return model, rep


def test_saddle_against_truth(frames, saddle_report):
    model, rep = saddle_report
    tr = true_errors(frames["saddle"], model)
    assert tr["missing"] <= 1 and tr["unmatched"] == 0
    assert tr["matched"] >= 0.95 * tr["seen2"]
    assert tr["err3"].mean() <= 0.04 and tr["err3"].max() <= 0.12   # 10 views at 1280 px
    assert rep["rms_px"] <= 0.1
    # the dots' radius for the centroid correction, measured from their image areas
    truth = json.loads((frames["saddle"] / "truth.json").read_text())
    assert rep["stats"]["dot_radius_mm"] == pytest.approx(truth["dot_radius_mm"], rel=0.06)
    # the report's own truth section says the same
    assert rep["truth"]["matched"] == tr["matched"]
    assert rep["truth"]["error_mm"]["mean_3d"] == pytest.approx(tr["err3"].mean(), abs=1e-5)
    # Table 1 layout and the covariance agreeing with the true error within a factor 2
    t1 = rep["table1"]
    assert len(t1["Average"]) == len(t1["Maximum"]) == len(t1["columns"]) == 5
    e95_true = np.mean(np.percentile(tr["abs"], 95, axis=0))
    assert 0.5 < np.mean(t1["Average"][:3]) / e95_true < 2.0
    pts, cols = read_ply_points(model / "points.ply")
    assert len(pts) == rep["points"] and np.all(cols["sx"] > 0) and np.all(cols["n_views"] >= 2)
    assert {"detections.json", "poses.json"} <= {p.name for p in model.iterdir()}


def test_spurious_blobs_keep_the_error(frames, saddle_report, tmp_path):
    model, _ = saddle_report
    clean = true_errors(frames["saddle"], model)
    code, _rep = run_reconstruct(frames["saddle_spurious"], tmp_path / "m")
    assert code == 0
    tr = true_errors(frames["saddle_spurious"], tmp_path / "m")
    assert tr["unmatched"] == 0
    assert tr["matched"] >= clean["matched"] - 1
    assert tr["err3"].mean() <= 1.5 * clean["err3"].mean()


@pytest.mark.parametrize("scene", ["cylinder", "sculpture"])
def test_developable_and_sculpture_scenes(frames, tmp_path, scene):
    code, rep = run_reconstruct(frames[scene], tmp_path / "m")
    assert code == 0
    tr = true_errors(frames[scene], tmp_path / "m")
    assert tr["matched"] >= 0.9 * tr["seen2"]
    assert tr["err3"].mean() <= 0.06 and tr["err3"].max() <= 0.2
    assert rep["rms_px"] <= 0.1


def _copy(src: Path, dst: Path, names: list[str] | None = None) -> Path:
    dst.mkdir()
    for p in src.iterdir():
        if names is None or p.name in names or not p.name.startswith("view_"):
            os.symlink(p, dst / p.name)
    return dst


def test_corrupt_and_foreign_frames_are_named_and_skipped(frames, tmp_path, capsys):
    d = _copy(frames["saddle"], tmp_path / "f")
    (d / "view_900.png").write_bytes(b"\x89PNG\r\n\x1a\n not really a png")
    noise = np.random.default_rng(0).integers(0, 255, (RES[1], RES[0]), dtype=np.uint8)
    cv2.imwrite(str(d / "view_901.png"), noise)       # a frame of something else
    cv2.imwrite(str(d / "view_902.png"), noise[:100, :100])
    code, rep = run_reconstruct(d, tmp_path / "m")
    assert code == 0
    ex = rep["excluded_frames"]
    assert set(ex) == {"view_900.png", "view_901.png", "view_902.png"}
    assert "corrupt" in ex["view_900.png"] and "coded targets" in ex["view_901.png"] and "100x100" in ex["view_902.png"]
    assert true_errors(d, tmp_path / "m")["err3"].mean() <= 0.04
    assert "not used: view_901.png" in capsys.readouterr().out


def test_too_few_views_keeps_what_was_computed(frames, tmp_path, capsys):
    d = _copy(frames["saddle"], tmp_path / "f", names=["view_000.png", "view_001.png"])
    noise = np.random.default_rng(1).integers(0, 255, (RES[1], RES[0]), dtype=np.uint8)
    cv2.imwrite(str(d / "view_777.png"), noise)
    model = tmp_path / "m"
    model.mkdir()
    (model / "points.ply").write_text("previous result\n")
    code, rep = run_reconstruct(d, model)
    errs = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("cellctl reconstruct: error:")]
    assert code != 0 and rep is None
    assert len(errs) == 1 and "too few views" in errs[0] and "view_777.png" in errs[0]
    assert (model / "points.ply").read_text() == "previous result\n"        # nothing lost
    det = json.loads((model / "detections.json").read_text())                # what was computed is kept
    assert [f["frame"] for f in det["frames"]] == ["view_000.png", "view_001.png", "view_777.png"]


def test_missing_inputs_give_one_line_errors(frames, tmp_path, capsys):
    assert main(["reconstruct", str(tmp_path / "nope"), "--camera", "x.json", "-o", str(tmp_path / "m")]) != 0
    assert "no such folder" in capsys.readouterr().err
    assert main(["reconstruct", str(frames["saddle"]), "--camera", str(tmp_path / "none.json"),
                 "-o", str(tmp_path / "m")]) != 0
    assert "camera description not found" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    shutil.copy(frames["saddle"] / "camera.json", empty)
    assert main(["reconstruct", str(empty), "--camera", str(empty / "camera.json"), "-o", str(tmp_path / "m")]) != 0
    assert "no image frames" in capsys.readouterr().err
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    assert main(["reconstruct", str(frames["saddle"]), "--camera", str(frames["saddle"] / "camera.json"),
                 "-o", str(blocker)]) != 0
    assert "cannot create the model folder" in capsys.readouterr().err
    assert main(["reconstruct", str(frames["saddle"]), "--camera", str(frames["saddle"] / "camera.json"),
                 "-o", str(tmp_path / "m"), "--dot-radius", "-1"]) != 0
    assert "--dot-radius -1.0: give the dots' radius in mm" in capsys.readouterr().err


def test_parallel_detection_gives_the_same_detections(frames, saddle_report, tmp_path):
    model, _ = saddle_report
    code, rep = run_reconstruct(frames["saddle"], tmp_path / "m", "--jobs", "2")
    assert code == 0
    one = json.loads((model / "detections.json").read_text())
    two = json.loads((tmp_path / "m" / "detections.json").read_text())
    assert one == two


def test_without_truth_the_report_has_no_truth_section(frames, tmp_path, capsys):
    d = tmp_path / "f"
    d.mkdir()
    for p in frames["saddle"].iterdir():
        if p.name != "truth.json":
            os.symlink(p, d / p.name)
    code, rep = run_reconstruct(d, tmp_path / "m")
    assert code == 0
    assert "truth" not in rep and "table1_truth" not in rep
    assert rep["points"] >= 50 and rep["rms_px"] <= 0.1
    assert "vs truth" not in capsys.readouterr().out
