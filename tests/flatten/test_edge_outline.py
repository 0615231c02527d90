"""The outline derived from an edge-target row follows curved rims and keeps straight runs and corners.

Targets are placed as the simulator places them (``simulators.camera.edge_targets.target_centres``,
3 mm inside the rim, at most 10 mm apart, one on every corner) or along a shape's exact inset line
(shapely), then shifted by seeded noise of 0.005 mm rms per axis (the reconstructions measure them
to 0.005-0.008 mm rms). The derived outline is checked against the true rim: the analytic circle,
ellipse or rectangle, not the code. A polygon through targets 10 mm apart on a 157 mm radius cuts
the arcs by s^2 / 8R = 0.08 mm; the curve must not.
"""

from __future__ import annotations

import numpy as np
import shapely
import shapely.affinity

from cellctl.flatten.edge_outline import edge_target_outline
from simulators.camera.edge_targets import target_centres
from simulators.camera.scenes import make_scene

INSET, SPACING, NOISE = 3.0, 10.0, 0.005


def _noisy(targets: np.ndarray, seed: int, noise: float = NOISE) -> np.ndarray:
    return targets + np.random.default_rng(seed).normal(0.0, noise, targets.shape)


def _along(rim: shapely.Polygon, corners: list[tuple[float, float]] = ()) -> np.ndarray:  # type: ignore[assignment]
    """Targets along ``rim``'s inset line as the simulator places them: on the given corners and
    evenly between them (or all round), at most SPACING mm apart."""
    line = rim.buffer(-INSET, join_style="mitre").exterior
    marks = sorted(line.project(shapely.Point(c)) for c in corners) or [0.0]
    stops = []
    for m0, m1 in zip(marks, marks[1:] + [marks[0] + line.length]):
        n = int(np.ceil((m1 - m0) / SPACING))
        stops.extend(m0 + (m1 - m0) * np.arange(n) / n)
    return np.array([[p.x, p.y] for p in shapely.line_interpolate_point(line, np.mod(stops, line.length))])


def _off(outline: np.ndarray, rim: shapely.Polygon) -> tuple[float, float]:
    """(max distance of the outline's points from the rim, max distance of the rim's points, every
    0.5 mm, from the outline) in mm."""
    dense = np.asarray(rim.exterior.segmentize(0.5).coords)
    return (float(shapely.distance(shapely.points(outline), rim.exterior).max()),
            float(shapely.distance(shapely.points(dense), shapely.Polygon(outline).exterior).max()))


def test_a_round_rim_is_followed_not_cut_by_chords() -> None:
    scene = make_scene("sphere")                                  # a cap over the disc of radius 160 mm
    tgt = _noisy(target_centres(scene, INSET, SPACING), seed=1)
    assert len(tgt) == 99
    disc = shapely.Point(0, 0).buffer(160.0, quad_segs=4000)
    chords = _off(np.asarray(shapely.Polygon(tgt).buffer(INSET, join_style="mitre").exterior.coords)[:-1], disc)
    out = edge_target_outline(tgt, INSET)
    radius = np.hypot(out[:, 0], out[:, 1])
    print(f"circle: outline radius {radius.min():.4f}..{radius.max():.4f} mm (true 160), "
          f"polygon through the targets: rim gap {chords[1]:.4f} mm")
    assert np.abs(radius - 160.0).max() < 0.015 and max(_off(out, disc)) < 0.015
    assert chords[1] > 0.07                                              # the chords' sagitta


def test_an_ellipse_is_followed_where_its_curvature_changes() -> None:
    rim = shapely.affinity.scale(shapely.Point(0, 0).buffer(160.0, quad_segs=4000), 1.0, 90.0 / 160.0)
    out = edge_target_outline(_noisy(_along(rim), seed=2), INSET)
    off, gap = _off(out, rim)
    print(f"ellipse 320 x 180 mm: outline off the rim max {off:.4f} mm, rim gap max {gap:.4f} mm")
    assert off < 0.02 and gap < 0.02


def test_straight_runs_and_corners_stay_sharp_and_straight() -> None:
    """The cylinder's rim, 300 x 256 mm: its targets with noise, then again with one corner target missing."""
    scene = make_scene("cylinder")
    rect = shapely.box(-150.0, -128.0, 150.0, 128.0)
    tgt = _noisy(target_centres(scene, INSET, SPACING), seed=3)
    for row in (tgt, tgt[~np.all(np.abs(np.abs(tgt) - [147.0, 125.0]) < 0.1, axis=1) | (tgt[:, 0] < 0)
                        | (tgt[:, 1] < 0)]):
        out = edge_target_outline(row, INSET)
        off, gap = _off(out, rect)
        corner = np.min(np.hypot(out[:, 0] - 150.0, out[:, 1] - 128.0))
        print(f"rectangle, {len(row)} targets: off the rim max {off:.4f} mm, rim gap {gap:.4f} mm, "
              f"corner (150, 128) {corner:.4f} mm off")
        assert off < 0.01 and gap < 0.01 and corner < 0.015
        assert shapely.Polygon(out).symmetric_difference(rect).area < 0.01 * rect.length
    assert len(row) == len(tgt) - 1


def test_a_rim_of_corners_straight_runs_and_an_arc() -> None:
    """A D: a half disc of radius 100 mm on a 200 x 50 mm bar (two corners; the bar's sides run into
    the arc tangentially, where the rim's curvature jumps from 0 to 1/100 mm^-1 between two targets)."""
    d = shapely.Point(0, 0).buffer(100.0, quad_segs=4000).intersection(shapely.box(-100, 0, 100, 100))
    d = d.union(shapely.box(-100.0, -50.0, 100.0, 0.0))
    tgt = _noisy(_along(d, [(-97.0, -47.0), (97.0, -47.0)]), seed=4)
    out = edge_target_outline(tgt, INSET)
    off, gap = _off(out, d)
    chords = _off(np.asarray(shapely.Polygon(tgt).buffer(INSET, join_style="mitre").exterior.coords)[:-1], d)
    print(f"D: outline off the rim max {off:.4f} mm, rim gap {gap:.4f} (polygon through the targets {max(chords):.4f})")
    assert off < 0.03 and gap < 0.03 and max(chords) > 0.1
    for c in ((-100.0, -50.0), (100.0, -50.0)):
        assert np.min(np.hypot(out[:, 0] - c[0], out[:, 1] - c[1])) < 0.025   # pinned at the corner target


def test_a_stadium_without_corners_keeps_its_sides_straight() -> None:
    """A 300 x 160 mm stadium: 140 mm straight sides running tangentially into half discs of radius 80 mm."""
    rim = shapely.box(-70.0, -80.0, 70.0, 80.0)
    rim = rim.union(shapely.Point(-70, 0).buffer(80.0, quad_segs=4000)).union(shapely.Point(70, 0).buffer(80.0, quad_segs=4000))
    out = edge_target_outline(_noisy(_along(rim), seed=5), INSET)
    off, gap = _off(out, rim)
    side = out[(np.abs(out[:, 0]) < 60) & (out[:, 1] > 0)]
    print(f"stadium: outline off the rim max {off:.4f} mm, rim gap {gap:.4f}, top side y {side[:, 1].min():.4f}"
          f"..{side[:, 1].max():.4f} mm (true 80)")
    assert off < 0.03 and gap < 0.03
    assert np.abs(side[:, 1] - 80.0).max() < 0.01
