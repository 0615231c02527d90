"""The BAL reader, `cellctl ba`, and the solver on the real Ladybug problem-49-7776."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cellctl.cli import main
from cellctl.errors import GeometryError
from cellctl.photogrammetry.bal import bal_report, load_bal, parse_bal, solve_bal
from cellctl.photogrammetry.rotation import rotate_points

DATA = Path(__file__).resolve().parent.parent / "data" / "bal" / "problem-49-7776-pre.txt"


def bal_text(cams: np.ndarray, pts: np.ndarray, obs: list[tuple[int, int, float, float]]) -> str:
    lines = [f"{len(cams)} {len(pts)} {len(obs)}"]
    lines += [f"{c} {p} {x:.9e} {y:.9e}" for c, p, x, y in obs]
    lines += [f"{v:.16e}" for v in cams.ravel()] + [f"{v:.16e}" for v in pts.ravel()]
    return "\n".join(lines) + "\n"


def synthetic_bal(rng: np.random.Generator, n_cams: int = 5, n_pts: int = 40):
    """BAL cameras on a ring looking at the origin down their -z axis, f 500 px, mild distortion."""
    cams = []
    for i in range(n_cams):
        a = 2 * np.pi * i / n_cams
        c = np.array([10 * np.cos(a), 10 * np.sin(a), 3.0])
        back = c / np.linalg.norm(c)            # camera +z points away from the scene (BAL: looks down -z)
        x = np.cross([0, 0, 1.0], back)
        x /= np.linalg.norm(x)
        y = np.cross(back, x)
        r = np.stack([x, y, back])
        import cv2
        w = cv2.Rodrigues(r)[0].ravel()
        cams.append(np.r_[w, -r @ c, 500.0, -0.05, 0.01])
    cams = np.array(cams)
    pts = rng.uniform(-2, 2, (n_pts, 3))
    obs = []
    for ci, cam in enumerate(cams):
        p = rotate_points(np.tile(cam[:3], (n_pts, 1)), pts) + cam[3:6]
        q = -p[:, :2] / p[:, 2:3]
        r2 = np.sum(q * q, axis=1)
        uv = q * (cam[6] * (1 + cam[7] * r2 + cam[8] * r2 * r2))[:, None]
        uv += rng.normal(0, 0.5, uv.shape)
        obs += [(ci, k, float(uv[k, 0]), float(uv[k, 1])) for k in range(n_pts)]
    return cams, pts, obs


def test_parse_and_drop_behind_camera(tmp_path):
    rng = np.random.default_rng(0)
    cams, pts, obs = synthetic_bal(rng)
    pts_bad = pts.copy()
    # put point 0 right behind camera 0: camera frame z > 0 means behind a BAL camera
    from cellctl.photogrammetry.rotation import rotation_matrices
    r0 = rotation_matrices(cams[:1, :3])[0]
    pts_bad[0] = r0.T @ (np.array([0.0, 0.0, 2.0]) - cams[0, 3:6])
    path = tmp_path / "p.txt"
    path.write_text(bal_text(cams, pts_bad, obs))
    bal = load_bal(path)
    assert bal.n_observations_read == len(obs)
    assert bal.dropped_behind >= 1
    assert len(bal.problem.uv) == len(obs) - bal.dropped_behind
    c2, p2, oc, op, uv = parse_bal(path.read_text())
    assert np.allclose(c2, cams) and np.allclose(p2, pts_bad) and len(uv) == len(obs)


def test_synthetic_bal_converges(tmp_path):
    rng = np.random.default_rng(1)
    cams, pts, obs = synthetic_bal(rng)
    start_cams = cams.copy()
    start_cams[:, :6] += rng.normal(0, 0.02, (len(cams), 6))
    start_pts = pts + rng.normal(0, 0.1, pts.shape)
    path = tmp_path / "p.txt"
    path.write_text(bal_text(start_cams, start_pts, obs))
    bal = load_bal(path)
    res = solve_bal(bal)
    rep = bal_report(bal, res)
    truth_path = tmp_path / "truth.txt"
    truth_path.write_text(bal_text(cams, pts, obs))
    from cellctl.photogrammetry.ba import BAOptions
    at_truth = solve_bal(load_bal(truth_path), BAOptions(max_iterations=1)).initial_cost
    assert rep["final_cost"] <= at_truth          # the minimum is no worse than the true parameters
    assert rep["final_cost"] < 0.05 * rep["initial_cost"]
    assert 0.3 < rep["rms_px"] < 0.5  # below the injected 0.5 px by the degrees of freedom used


@pytest.mark.parametrize("text,what", [
    ("", "not a BAL problem"), ("2 3 x", "bad BAL header"), ("1 1 2\n0 0 1 2\n", "truncated"),
    ("1 1 1\n0 5 1 2\n" + "0 " * 12, "outside"), ("1 1 1\n0 0 1 2\n" + "nan " * 12, "NaN"),
])
def test_malformed_bal_names_the_problem(text, what):
    with pytest.raises(GeometryError, match=what):
        parse_bal(text, "bad.txt")


def test_cli_reports_and_errors(tmp_path, capsys):
    rng = np.random.default_rng(2)
    cams, pts, obs = synthetic_bal(rng)
    path = tmp_path / "p.txt"
    path.write_text(bal_text(cams, pts, obs))
    rep_path = tmp_path / "r.json"
    assert main(["ba", str(path), "--report", str(rep_path), "--loss", "huber"]) == 0
    rep = json.loads(rep_path.read_text())
    for key in ("initial_cost", "final_cost", "iterations", "time_s", "rms_px"):
        assert key in rep
    assert rep["loss"] == "huber"
    bad = tmp_path / "bad.txt"
    bad.write_text("3 3\n")
    assert main(["ba", str(bad)]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.txt" in err[0]


def test_real_ladybug_problem_reaches_ceres_cost():
    bal = load_bal(DATA)
    assert bal.dropped_behind == 31
    res = solve_bal(bal)
    rep = bal_report(bal, res)
    assert abs(rep["initial_cost"] - 850802) < 1.0
    assert rep["final_cost"] <= 13310.0          # Ceres 2.2: 13,308.5
    assert abs(rep["rms_px"] - 0.647) < 0.001
