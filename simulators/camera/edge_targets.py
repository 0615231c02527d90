"""Edge targets: uncoded round targets stuck along the part's rim at a known inset, as photogrammetry
shops measure a part's edge.

The inset is measured in the base-plate x, y (the frame in which the operator describes a part's
outline): each target's centre lies ``inset`` mm inside the rim, perpendicular to it in x, y, and
the targets follow that inset line about ``spacing`` mm apart, one on every corner of it.  They are
drawn exactly as the projected dots (a disc of the dots' radius in x, y lifted onto the surface), so
the reconstruction measures them as it measures dots.  So that no projected dot overlaps a target,
the projector is blanked in a band along the rim (projected dots whose centre lies within
``inset + 2 x`` the dot's reach of the rim, on either side, are not projected).  Lengths mm.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import cKDTree
from scipy.special import erfc

from simulators.camera.render import DotGrid, SceneModel
from simulators.camera.scenes import Surface

#: corners of the inset line that always get a target: a turn above this (rad)
CORNER_TURN = np.radians(20.0)


def rim_polygon(surface: Surface, n: int = 800) -> np.ndarray:
    """The part's rim (k, 2) mm in x, y: the boundary of its domain, counter-clockwise, not repeated."""
    t = np.linspace(0.0, 1.0, n // 4, endpoint=False)
    one, zero = np.ones_like(t), np.zeros_like(t)
    x, y = surface.xy(np.concatenate([t, one, 1 - t, zero]), np.concatenate([zero, t, one, 1 - t]))
    return np.column_stack([x, y])


def target_centres(surface: Surface, inset: float, spacing: float) -> np.ndarray:
    """Target centres (m, 2) mm in x, y: along the rim offset ``inset`` mm inwards (mitred corners),
    on every corner of that line and evenly between them, at most ``spacing`` mm apart."""
    import shapely

    rim = shapely.Polygon(rim_polygon(surface)).buffer(0)
    line = rim.buffer(-inset, join_style="mitre", mitre_limit=10.0)
    ring = np.asarray(line.exterior.coords)[:-1]
    ring = np.asarray(shapely.Polygon(ring).simplify(1e-3).exterior.coords)[:-1]
    prev, nxt = np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0)
    a, b = ring - prev, nxt - ring
    turn = np.abs(np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.einsum("ij,ij->i", a, b)))
    corners = np.nonzero(turn > CORNER_TURN)[0]
    closed = np.vstack([ring, ring[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    marks = np.sort(s[corners]) if len(corners) else np.array([0.0])
    stops = []
    for k, m0 in enumerate(marks):
        m1 = marks[k + 1] if k + 1 < len(marks) else marks[0] + total
        count = max(1, int(np.ceil((m1 - m0) / spacing - 1e-9)))
        stops.extend(m0 + (m1 - m0) * np.arange(count) / count)
    stops = np.mod(np.asarray(stops), total)
    return np.column_stack([np.interp(stops, s, closed[:, 0]), np.interp(stops, s, closed[:, 1])])


@dataclass(frozen=True)
class TargetedDots(DotGrid):
    """The projected grid with the band along the rim blanked, plus the edge targets (same disc)."""

    targets: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))   # (m, 2) mm target centres
    blanked: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))   # (b, 2) mm dots not projected

    def intensity(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Light 0..1 at points (x, y) mm: the grid's dots but the blanked ones, and the targets."""
        base = DotGrid.intensity(self, x, y)
        if len(self.blanked):              # the grid centre each point takes its light from, if blanked
            xs, ys = self.axes()
            cx = np.clip(self.offset + np.round((x - self.offset) / self.pitch) * self.pitch, xs[0], xs[-1])
            cy = np.clip(self.offset + np.round((y - self.offset) / self.pitch) * self.pitch, ys[0], ys[-1])
            d, _ = cKDTree(self.blanked).query(np.column_stack([np.ravel(cx), np.ravel(cy)]),
                                               distance_upper_bound=1e-6 * self.pitch)
            base = np.where(np.isfinite(d).reshape(np.shape(x)), np.float32(0), base)
        if len(self.targets):
            q = np.column_stack([np.ravel(x), np.ravel(y)])
            d, _ = cKDTree(self.targets).query(q, distance_upper_bound=self.radius + 8 * self.edge)
            lit = (0.5 * erfc((d - self.radius) / (np.sqrt(2.0) * self.edge))).reshape(np.shape(x))
            base = np.maximum(base, lit.astype(np.float32))
        return base.astype(np.float32)


def with_edge_targets(scene: SceneModel, inset: float, spacing: float) -> tuple[SceneModel, np.ndarray]:
    """``scene`` with edge targets added (their truth points appended to the dots, on the surface) and
    the projected dots in the band along the rim removed; returns (scene, indices of the targets in
    the scene's dot points)."""
    import shapely

    surf, grid = scene.surface, scene.dots
    reach = grid.radius + 3 * grid.edge
    band = inset + 2 * reach
    rim = shapely.Polygon(rim_polygon(surf)).buffer(0).exterior
    centres = grid.centres()
    near = shapely.distance(shapely.points(centres), rim) < band
    blanked = centres[near]
    dist_pts = shapely.distance(shapely.points(scene.dot_points[:, :2]), rim)
    keep = dist_pts >= band
    tc = target_centres(surf, inset, spacing)
    tz = surf.f(tc[:, 0], tc[:, 1])
    points = np.concatenate([scene.dot_points[keep], np.column_stack([tc, tz])])
    kinds = [k for k, ok in zip(scene.dot_on, keep) if ok] + ["surface"] * len(tc)
    split = scene.split_dots
    if len(split):
        split = split[shapely.distance(shapely.points(split), rim) >= band]
    dots = TargetedDots(grid.pitch, grid.offset, grid.radius, grid.edge, grid.footprint, tc, blanked)
    ids = np.arange(int(keep.sum()), len(points))
    return replace(scene, dots=dots, dot_points=points, dot_on=kinds, split_dots=split), ids
