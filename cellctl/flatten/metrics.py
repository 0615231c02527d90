"""Distortion figures in the form of the seed paper's Table 2.

* distance deformation of a node pair (mesh edge): ``|l2D - l3D| / l3D * 100`` (%);
* angular distortion of an angle between two segments at a node: ``|a2D - a3D| / a3D * 100`` (%);
* per iteration: mean and maximum of each over all pairs / angles; total error = the two means added.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from cellctl.flatten.energy import Energy

DEFINITIONS = {
    "distance_deformation_pct": "per mesh edge (node pair) |l_2D - l_3D| / l_3D * 100; mean and max over all edges",
    "angular_distortion_pct": ("per angle between two segments meeting at a node (grid: between the u- and "
                               "v-isoparametric curves at every quad corner; general mesh: every triangle corner) "
                               "|a_2D - a_3D| / a_3D * 100, a_2D signed so a fold counts fully; mean and max"),
    "total_error": "mean distance deformation + mean angular distortion (percentage points), as in Table 2",
    "curve_turn_error_deg": ("grids: per interior node of every u- and v-curve, |planar turning angle - turning "
                             "angle of the chords projected on the tangent plane| in degrees (geodesic "
                             "curvature preservation); mean and max"),
    "area_change_pct": "(area_2D - area_3D) / area_3D * 100 over the whole mesh",
}


@dataclass(frozen=True)
class DistortionRow:
    """One line of the Table-2 style report (all values in %)."""

    iteration: int
    dist_mean: float
    dist_max: float
    angle_mean: float
    angle_max: float
    total: float
    cost: float
    flipped: int
    turn_mean_deg: float = 0.0
    turn_max_deg: float = 0.0
    w_angle: float = 0.0

    def as_dict(self) -> dict:
        return asdict(self)


def distortion_row(energy: Energy, x: np.ndarray, iteration: int) -> DistortionRow:
    """Table-2 figures for layout ``x`` (n, 2) mm against ``energy``'s 3D targets."""
    d = np.abs(energy.distance_strain(x)) * 100.0
    a = np.abs(energy.angle_error(x)) * 100.0
    t = np.degrees(np.abs(energy.turn_error(x))) if len(energy.turns) else np.zeros(1)
    return DistortionRow(iteration, float(d.mean()), float(d.max()), float(a.mean()), float(a.max()),
                         float(d.mean() + a.mean()), energy.cost(x), int(len(energy.flipped(x))),
                         float(t.mean()), float(t.max()), float(np.mean(energy.w_angle)))


def format_table(rows: list[DistortionRow]) -> str:
    """The rows as a text table like the paper's Table 2 (plus curve turning error where measured)."""
    turns = any(r.turn_max_deg > 0 for r in rows)
    head = "iteration   dist mean %   dist max %   angle mean %   angle max %   total   flipped"
    lines = [head + ("   turn mean deg   turn max deg" if turns else "")]
    for r in rows:
        name = "initial" if r.iteration == 0 else str(r.iteration)
        line = (f"{name:>9}   {r.dist_mean:11.4f}   {r.dist_max:10.4f}   {r.angle_mean:12.4f}   "
                f"{r.angle_max:11.4f}   {r.total:6.4f}   {r.flipped:7d}")
        if turns:
            line += f"   {r.turn_mean_deg:13.4f}   {r.turn_max_deg:12.4f}"
        lines.append(line)
    return "\n".join(lines)
