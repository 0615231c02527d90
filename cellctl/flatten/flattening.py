"""The flatten stage's result, :class:`Flattening`: the 3D mesh, its layout and the pattern geometry in
one frame, turned so the grain direction is +x with its bounding box starting at (0, 0)
(:func:`orient`), and its figures (:func:`summary`). Lengths mm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cellctl.flatten.energy import Energy, signed_areas
from cellctl.flatten.solve import SolveResult


@dataclass
class Flattening:
    """Result: 3D mesh (``vertices`` mm, ``faces``), its layout ``flat`` (n, 2) mm, the energy and
    solver record, and the pattern geometry (``outline``, ``marks``, ``grain``) in the same frame."""

    vertices: np.ndarray
    faces: np.ndarray
    flat: np.ndarray
    energy: Energy
    solve: SolveResult
    kind: str
    start: str
    outline: np.ndarray
    marks: list[np.ndarray] = field(default_factory=list)
    grain: tuple[np.ndarray, np.ndarray] | None = None
    grid_shape: tuple[int, int] | None = None
    seconds: float = 0.0
    notes: list[str] = field(default_factory=list)
    fit: dict = field(default_factory=dict)
    weights: dict = field(default_factory=dict)
    cuts: list[np.ndarray] = field(default_factory=list)
    surface: object = None                  # the fitted B-spline surface (flatten_surface)
    outline_3d: np.ndarray | None = None    # the outline's points on that surface (k, 3) mm


def orient(fl: Flattening, direction: np.ndarray) -> None:
    """Rotate ``direction`` (2,) onto +x and put the bounding-box corner at the origin, in place."""
    ang = float(np.arctan2(direction[1], direction[0]))
    c, s = np.cos(-ang), np.sin(-ang)
    rot = np.array([[c, -s], [s, c]])

    def tf(p: np.ndarray) -> np.ndarray:
        return np.asarray(p) @ rot.T

    flat = tf(fl.flat)
    outline = tf(fl.outline)
    lo = np.minimum(flat.min(0), outline.min(0))
    fl.flat = flat - lo
    fl.outline = outline - lo
    fl.marks = [tf(m) - lo for m in fl.marks]
    if fl.grain is not None:
        fl.grain = (tf(fl.grain[0]) - lo, tf(fl.grain[1]) - lo)
    fl.solve.x = fl.flat


def grain_arrow(flat: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The grain arrow's two ends (flat mm): through the layout's centre along ``direction`` (2,), 20 % of
    the layout's largest extent long."""
    c = flat.mean(0)
    ext = float((flat.max(0) - flat.min(0)).max())
    d = direction / np.linalg.norm(direction) * 0.1 * ext
    return c - d, c + d


def summary(fl: Flattening) -> dict:
    """Areas (mm^2), boundary lengths (mm) and fold count of the final layout."""
    v, f, x = fl.vertices, fl.faces, fl.flat
    a3 = float(0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum())
    a2 = float(signed_areas(x, f).sum())
    perim = float(np.linalg.norm(np.diff(np.vstack([fl.outline, fl.outline[:1]]), axis=0), axis=1).sum())
    return {"area_3d_mm2": a3, "area_flat_mm2": a2, "area_change_pct": (a2 - a3) / a3 * 100,
            "outline_length_mm": perim, "flipped_triangles": int(len(fl.energy.flipped(x))),
            "size_mm": (x.max(0) - x.min(0)).round(4).tolist()}
