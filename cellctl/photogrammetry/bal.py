"""Problems in the "Bundle Adjustment in the Large" (BAL) text format, solved by :mod:`ba`.

Format: a header ``n_cameras n_points n_observations``; one line ``cam point x y`` an
observation (px, origin at the image centre); then 9 numbers a camera (angle-axis rad,
translation, f px, k1, k2) and 3 a point. The camera looks down -z (``p = -P / P.z``).
Observations whose point starts behind its camera (``P.z >= 0`` in camera coordinates) cannot
be projected meaningfully and are dropped before solving; :class:`BalProblem` says how many.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cellctl.errors import GeometryError
from cellctl.photogrammetry.ba import BAOptions, BAProblem, BAResult, solve
from cellctl.photogrammetry.projection import BalModel
from cellctl.photogrammetry.rotation import rotate_points


@dataclass
class BalProblem:
    """A BAL problem after dropping the observations behind their camera."""

    problem: BAProblem
    n_observations_read: int
    dropped_behind: int


def parse_bal(text: str, source: str = "<text>") -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Parse BAL text into ``(cams (nc,9), points (np,3), obs_cam, obs_pt, uv (no,2))``.

    Raises :class:`GeometryError` naming ``source`` and what is wrong when the text is malformed.
    """
    tokens = text.split()
    if len(tokens) < 3:
        raise GeometryError(f"{source}: not a BAL problem (no 'cameras points observations' header)")
    try:
        n_cam, n_pt, n_obs = (int(t) for t in tokens[:3])
    except ValueError as err:
        raise GeometryError(f"{source}: bad BAL header {' '.join(tokens[:3])!r}") from err
    if min(n_cam, n_pt, n_obs) <= 0:
        raise GeometryError(f"{source}: BAL header has a non-positive count ({n_cam} {n_pt} {n_obs})")
    need = 3 + 4 * n_obs + 9 * n_cam + 3 * n_pt
    if len(tokens) < need:
        raise GeometryError(f"{source}: truncated BAL problem: {len(tokens)} numbers, header needs {need}")
    try:
        obs = np.array(tokens[3:3 + 4 * n_obs], dtype=float).reshape(n_obs, 4)
        params = np.array(tokens[3 + 4 * n_obs:need], dtype=float)
    except ValueError as err:
        raise GeometryError(f"{source}: non-numeric value in BAL problem: {err}") from err
    obs_cam = obs[:, 0].astype(np.intp)
    obs_pt = obs[:, 1].astype(np.intp)
    bad = np.flatnonzero((obs_cam < 0) | (obs_cam >= n_cam) | (obs_pt < 0) | (obs_pt >= n_pt))
    if len(bad):
        i = int(bad[0])
        raise GeometryError(f"{source}: observation {i + 1} refers to camera {obs_cam[i]} / point {obs_pt[i]}"
                            f" outside 0..{n_cam - 1} / 0..{n_pt - 1}")
    if not np.all(np.isfinite(params)) or not np.all(np.isfinite(obs)):
        raise GeometryError(f"{source}: BAL problem holds NaN or infinite values")
    cams = params[: 9 * n_cam].reshape(n_cam, 9)
    points = params[9 * n_cam:].reshape(n_pt, 3)
    return cams, points, obs_cam, obs_pt, obs[:, 2:4].copy()


def load_bal(path: str | Path) -> BalProblem:
    """Read a BAL file and drop the observations whose point is behind its camera."""
    p = Path(path)
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise GeometryError(f"{p}: cannot read BAL problem: {err}") from err
    cams, points, obs_cam, obs_pt, uv = parse_bal(text, str(p))
    z = rotate_points(cams[obs_cam, :3], points[obs_pt])[:, 2] + cams[obs_cam, 5]
    front = z < 0.0
    prob = BAProblem(BalModel(), cams, points, obs_cam[front], obs_pt[front], uv[front])
    return BalProblem(prob, len(uv), int((~front).sum()))


def solve_bal(bal: BalProblem, opts: BAOptions | None = None) -> BAResult:
    """Solve a loaded BAL problem."""
    return solve(bal.problem, opts)


def bal_report(bal: BalProblem, result: BAResult) -> dict:
    """The report of ``cellctl ba``: costs 1/2 sum r^2 (px^2), time s.

``rms_px`` is the RMS over image coordinates ``sqrt(sum r^2 / (2 n))`` (Ceres' figure);
``max_px`` the largest residual norm of one observation."""
    r = result.residuals
    n = len(r)
    return {
        "n_cameras": int(bal.problem.cams.shape[0]),
        "n_points": int(bal.problem.points.shape[0]),
        "n_observations_read": bal.n_observations_read,
        "n_observations": n,
        "dropped_behind_camera": bal.dropped_behind,
        "initial_cost": result.initial_cost,
        "final_cost": result.final_cost,
        "iterations": result.iterations,
        "successful_iterations": result.successful,
        "termination": result.termination,
        "time_s": result.time_s,
        "rms_px": float(np.sqrt(np.sum(r * r) / (2 * n))),  # per image coordinate
        "max_px": float(np.sqrt(np.max(np.sum(r * r, axis=1)))),
    }
