"""The part's outline from its measured edge-target row (targets a known inset inside the rim).

The row is split at its corners (turns of the polygon simplified to straight runs, a corner whose
target was not measured restored as the meeting point of its two runs); between corners the
targets are followed by a smoothing parametric cubic spline (scipy's FITPACK, ``make_splprep``)
pinned at the corners, allowed to stand off the targets by their measurement noise: a straight run
stays straight, a curved rim is followed where a polygon through the targets would cut its arcs
(a chord's sagitta, s^2 / 8R).  The curve is then offset outwards by the inset, mitred at the
corners.  Lengths mm, angles degrees where named so.
"""

from __future__ import annotations

import numpy as np

from cellctl.errors import GeometryError

#: a missed corner target: between two straight runs of the row (each longer than this x the targets'
#: spacing, turning by more than CORNER_TURN_DEG) a chamfer shorter than it is replaced by the runs' meeting point
CORNER_RUN_FACTOR = 2.5
CORNER_TURN_DEG = 30.0
#: the row simplified to straight runs: a target within this (mm) of a run is on it
RUN_TOLERANCE_MM = 0.25
#: a run between corners bowing less than this (mm: the sagitta of the parabola best fitting the targets'
#: offsets from the chord, beside a tilt) is straight: its chord, the targets' noise is not followed
STRAIGHT_BOW_MM = 0.02
#: the targets' measurement noise across the row (mm, rms; the simulated reconstructions: 0.005-0.008):
#: a curved run's smoothing curve stands off them by this, a straight run's robust line weighs them on it
ROW_NOISE_MM = 0.005
#: the smooth curve is sampled this far apart (mm) before it is offset
SAMPLE_STEP_MM = 1.0


def _restore_corners(ring: np.ndarray, spacing: float) -> np.ndarray:
    """``ring`` (k, 2) mm, a closed polygon simplified to its straight runs: where two long runs meet
    through one short chord (the corner target was not measured, so the row cuts the corner), the
    chord is replaced by the intersection of the two runs' lines."""
    out = [p for p in ring]
    i = 0
    while len(out) >= 5 and i < len(out):
        k = len(out)
        a, b, c, d = (out[(i + j) % k] for j in range(4))       # runs a-b and c-d, chord b-c
        r1, ch, r2 = b - a, c - b, d - c
        l1, lc, l2 = (float(np.hypot(*x)) for x in (r1, ch, r2))
        cross = r1[0] * r2[1] - r1[1] * r2[0]
        turn = np.degrees(np.arctan2(abs(cross), float(r1 @ r2)))
        if min(l1, l2) > CORNER_RUN_FACTOR * spacing and lc < CORNER_RUN_FACTOR * spacing and turn > CORNER_TURN_DEG:
            t = ((c - a)[0] * r2[1] - (c - a)[1] * r2[0]) / cross
            x = a + t * r1
            if np.hypot(*(x - b)) < CORNER_RUN_FACTOR * spacing and np.hypot(*(x - c)) < CORNER_RUN_FACTOR * spacing:
                j1, j2 = (i + 1) % k, (i + 2) % k
                out[j1] = x
                del out[j2]
                continue
        i += 1
    return np.asarray(out)


def _turns_deg(ring: np.ndarray) -> np.ndarray:
    """Turn (degrees, unsigned) of the closed polygon ``ring`` (k, 2) mm at each vertex."""
    a, b = ring - np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0) - ring
    return np.degrees(np.abs(np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.einsum("ij,ij->i", a, b))))


def _bow(pts: np.ndarray) -> float:
    """How far (mm) the points ``pts`` (m, 2) mm bow off the chord from the first to the last: the
    sagitta of the least-squares parabola (beside a line: a tilt or shift is not a bow) through their
    offsets from the chord, over the position along it."""
    d = (pts[-1] - pts[0]) / np.linalg.norm(pts[-1] - pts[0])
    rel = pts - pts[0]
    t = (rel @ d) / float(np.linalg.norm(pts[-1] - pts[0]))
    off = rel[:, 0] * d[1] - rel[:, 1] * d[0]
    coef, *_ = np.linalg.lstsq(np.column_stack([np.ones_like(t), t, 4 * t * (1 - t)]), off, rcond=None)
    return float(coef[2])


def _smooth_run(pts: np.ndarray, periodic: bool) -> np.ndarray:
    """Dense samples (j, 2) mm of the smoothing cubic through ``pts`` (m, 2) mm: from the first to the
    last point (both pinned; the last repeated) or, ``periodic``, around the closed row (not repeated)."""
    from scipy.interpolate import make_splprep

    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    n = max(2, int(np.ceil(length / SAMPLE_STEP_MM)))
    if len(pts) < 5:                                           # too few for a cubic: the chords
        return pts
    w = np.full(len(pts), 1.0 / ROW_NOISE_MM)
    if not periodic:
        w[[0, -1]] *= 1e3                                      # the corners stay where they are
    try:
        spl, _ = make_splprep(pts.T, w=w, s=float(len(pts)), bc_type="periodic" if periodic else None)
    except ValueError as err:
        raise GeometryError(f"the edge targets do not make a smooth row ({err})") from err
    u = np.linspace(0.0, 1.0, n + 1)
    out = np.asarray(spl(u)).T
    if not periodic:
        out[0], out[-1] = pts[0], pts[-1]
    return out[:-1] if periodic else out


def smooth_row(row: np.ndarray, spacing: float) -> np.ndarray:
    """The closed curve (k, 2) mm through the edge-target row ``row`` (m, 2) mm (a simple polygon, in
    order): corners kept (restored where the corner target is missing), smooth between them."""
    import shapely
    from shapely.geometry.polygon import orient

    ring = orient(shapely.Polygon(row), 1.0)
    targets = np.asarray(ring.exterior.coords)[:-1]
    simple = np.asarray(ring.simplify(RUN_TOLERANCE_MM).exterior.coords)[:-1]
    runs = _restore_corners(simple, spacing)
    fixed = shapely.Polygon(runs)
    if not fixed.is_valid:
        runs = simple
    corners = runs[_turns_deg(runs) > CORNER_TURN_DEG]
    if len(corners) == 0:
        return _smooth_run(np.vstack([targets, targets[:1]]), periodic=True)
    line = shapely.LinearRing(runs)
    at_corner = np.min(np.linalg.norm(targets[:, None] - corners[None], axis=2), axis=1) < 1e-9
    pts = np.concatenate([corners, targets[~at_corner]])
    s = shapely.line_locate_point(line, shapely.points(pts))
    s = np.mod(s - s[0], line.length)                           # from the first corner, around the row
    order = np.argsort(s, kind="stable")
    pts, is_corner = pts[order], order < len(corners)
    cut = np.append(np.nonzero(is_corner)[0], len(pts))
    closed = np.vstack([pts, pts[:1]])
    pieces = [closed[i0:i1 + 1] for i0, i1 in zip(cut[:-1], cut[1:])]
    lines = [_line(p) if len(p) == 2 or (len(p) >= 5 and abs(_bow(p)) < STRAIGHT_BOW_MM) else None for p in pieces]
    out = []
    for k, piece in enumerate(pieces):
        start = piece[0]
        if lines[k] is not None and lines[k - 1] is not None:   # between two straight runs: where they meet
            x = _meet(lines[k - 1], lines[k])
            if x is not None and np.hypot(*(x - start)) < 1.0:
                start = x
        out.append([start] if lines[k] is not None else _smooth_run(piece, periodic=False)[:-1])
    return np.concatenate(out)


def _line(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The line through ``pts`` (m, 2) mm, robust to a few mis-measured ones (scipy's least squares,
    Cauchy loss at the targets' noise ROW_NOISE_MM): (a point on it, its unit direction)."""
    from scipy.optimize import least_squares

    c = pts.mean(axis=0)
    q = pts - c
    d = np.linalg.svd(q)[2][0]
    fit = least_squares(lambda p: q[:, 0] * np.cos(p[0]) + q[:, 1] * np.sin(p[0]) - p[1],
                        [np.arctan2(d[0], -d[1]), 0.0], loss="cauchy", f_scale=ROW_NOISE_MM)
    n = np.array([np.cos(fit.x[0]), np.sin(fit.x[0])])
    return c + fit.x[1] * n, np.array([-n[1], n[0]])


def _meet(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> np.ndarray | None:
    """Where the lines ``a`` and ``b`` ((point, direction), mm) cross; None if (nearly) parallel."""
    m = np.column_stack([a[1], -b[1]])
    if abs(np.linalg.det(m)) < np.sin(np.radians(CORNER_TURN_DEG / 2)):
        return None
    t = np.linalg.solve(m, b[0] - a[0])
    return a[0] + t[0] * a[1]


def edge_target_outline(rim_xy: np.ndarray, inset: float) -> np.ndarray:
    """The part's outline (k, 2) mm in base-plate x, y from the measured edge-target row ``rim_xy``
    (m, 2) mm, in order around the part: the curve through the targets (:func:`smooth_row`; the
    polygon through them where that curve strays more than RUN_TOLERANCE_MM off one) offset outwards
    by the targets' ``inset`` mm (mitred corners: a target on each corner of the row gives the corner)."""
    import shapely

    row = np.asarray(rim_xy, dtype=float)
    ring = shapely.Polygon(row).buffer(0)
    if ring.geom_type != "Polygon" or ring.is_empty:
        raise GeometryError("the measured edge targets do not bound one region")
    spacing = float(np.median(np.linalg.norm(np.diff(np.vstack([row, row[:1]]), axis=0), axis=1)))
    targets = np.asarray(ring.exterior.coords)[:-1]
    try:
        curve = shapely.Polygon(smooth_row(targets, spacing))
    except GeometryError:
        curve = shapely.Polygon()
    if not (curve.is_valid and curve.area > 0) or \
            shapely.distance(shapely.points(targets), curve.exterior).max() > RUN_TOLERANCE_MM:
        curve = ring                                           # no smooth curve along them: the polygon
    out = curve.buffer(float(inset), join_style="mitre", mitre_limit=5.0).segmentize(2.0)
    return np.asarray(out.exterior.coords)[:-1]
