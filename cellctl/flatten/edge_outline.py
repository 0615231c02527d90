"""The part's outline from its measured edge-target row (targets a known inset inside the rim).

The row is split at its corners (turns of the polygon simplified to straight runs, a corner whose
target was not measured restored as the meeting point of its two runs).  A run between corners
that does not bow off its chord is a straight line (a robust fit to its targets; two straight runs
meet at their lines' crossing).  A curved run is followed by a smoothing parametric cubic spline
(scipy's FITPACK, ``make_splprep``) pinned at its corners and allowed to stand off the targets by
their measurement noise, where a polygon through the targets would cut the arcs between them (a
chord's sagitta, s^2 / 8R: 0.08 mm for targets 10 mm apart on a 157 mm radius).  Straight
stretches of a curved run (a stadium's sides) are lines too, and the arcs between them cubics
interpolating the targets, tangent to the lines at the joins (the curvature jumps there, which
one smooth spline would blur).  The curve is then offset outwards by the inset, mitred at the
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
#: a curved run's straight stretch: at least this many targets in line
STRAIGHT_SPAN = 5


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


def _smooth_run(pts: np.ndarray, periodic: bool,
                tangents: tuple[np.ndarray | None, np.ndarray | None] = (None, None)) -> np.ndarray:
    """Dense samples (j, 2) mm of the smoothing cubic through ``pts`` (m, 2) mm: from the first to the
    last point (both pinned; the last repeated) or, ``periodic``, around the closed row (not repeated).
    Where ``tangents`` gives an end's direction (a straight stretch joins there), the cubic
    interpolates the points with that end tangent (the rim's curvature may jump there)."""
    from scipy.interpolate import make_interp_spline, make_splprep

    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    n = max(2, int(np.ceil(length / SAMPLE_STEP_MM)))
    free = tangents[0] is None and tangents[1] is None
    if len(pts) < 3 or (len(pts) < 5 and free):                # too few for a cubic: the chords
        return pts
    u = np.linspace(0.0, 1.0, n + 1)
    if len(pts) >= 5:
        w = np.full(len(pts), 1.0 / ROW_NOISE_MM)
        if not periodic:
            w[[0, -1]] *= 1e3                                  # the corners stay where they are
        try:
            spl, _ = make_splprep(pts.T, w=w, s=float(len(pts)), bc_type="periodic" if periodic else None)
        except ValueError as err:
            raise GeometryError(f"the edge targets do not make a smooth row ({err})") from err
        if free:
            out = np.asarray(spl(u)).T
            if not periodic:
                out[0], out[-1] = pts[0], pts[-1]
            return out[:-1] if periodic else out
        ends = np.asarray(spl([0.0, 1.0], 1)).T
    else:
        ends = np.array([pts[1] - pts[0], pts[-1] - pts[-2]])
    t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    d0, d1 = (e if e is not None else f for e, f in zip(tangents, ends))
    d0, d1 = (np.asarray(d) / np.linalg.norm(d) for d in (d0, d1))
    d0 = d0 * np.sign(d0 @ (pts[1] - pts[0]))
    d1 = d1 * np.sign(d1 @ (pts[-1] - pts[-2]))
    spl = make_interp_spline(t, pts, k=3, bc_type=([(1, d0)], [(1, d1)]))
    return spl(u * t[-1])


def smooth_row(row: np.ndarray, spacing: float) -> np.ndarray:
    """The closed curve (k, 2) mm through the edge-target row ``row`` (m, 2) mm (a simple polygon, in
    order; ``spacing`` mm: the targets' usual spacing): corners kept (restored where the corner target
    is missing), straight runs and stretches straight, smooth between them (module docstring)."""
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
        loop = np.vstack([targets, targets[:1]])
        spans = _straight_spans(loop)
        if not spans:
            return _smooth_run(loop, periodic=True)
        pts, is_corner = np.roll(targets, -spans[0][0], axis=0), np.zeros(len(targets), bool)
    else:
        line = shapely.LinearRing(runs)
        at_corner = np.min(np.linalg.norm(targets[:, None] - corners[None], axis=2), axis=1) < 1e-9
        pts = np.concatenate([corners, targets[~at_corner]])
        s = shapely.line_locate_point(line, shapely.points(pts))
        s = np.mod(s - s[0], line.length)                       # from the first corner, around the row
        order = np.argsort(s, kind="stable")
        pts, is_corner = pts[order], order < len(corners)
    cut = np.append(np.nonzero(is_corner)[0], len(pts)) if is_corner.any() else np.array([0, len(pts)])
    closed = np.vstack([pts, pts[:1]])
    pieces: list[np.ndarray] = []                              # between corners and straight stretches
    lines: list[tuple[np.ndarray, np.ndarray] | None] = []      # a straight piece's line
    corner_start: list[bool] = []                               # the piece starts on a corner
    for i0, i1 in zip(cut[:-1], cut[1:]):
        piece = closed[i0:i1 + 1]
        if len(piece) == 2 or (len(piece) >= 5 and is_corner.any() and abs(_bow(piece)) < STRAIGHT_BOW_MM):
            pieces.append(piece)
            lines.append(_line(piece))
            corner_start.append(True)
            continue
        spans = _straight_spans(piece)
        edges = sorted({0, len(piece) - 1, *(i for span in spans for i in span)})
        for j0, j1 in zip(edges[:-1], edges[1:]):              # straight spans within a curved run
            pieces.append(piece[j0:j1 + 1])
            lines.append(_line(piece[j0:j1 + 1]) if (j0, j1) in spans else None)
            corner_start.append(j0 == 0 and bool(is_corner.any()))
    out = []
    for k, piece in enumerate(pieces):
        start = piece[0]
        if lines[k] is not None and lines[k - 1] is not None and corner_start[k]:
            x = _meet(lines[k - 1], lines[k])                   # between two straight runs: where they meet
            if x is not None and np.hypot(*(x - start)) < 1.0:
                start = x
        if lines[k] is not None:
            out.append([start])
            continue
        before = None if corner_start[k] or lines[k - 1] is None else lines[k - 1][1]
        after = lines[(k + 1) % len(pieces)]
        after = None if after is None or corner_start[(k + 1) % len(pieces)] else after[1]
        out.append(_smooth_run(piece, periodic=False, tangents=(before, after))[:-1])
    return np.concatenate(out)


def _straight_spans(pts: np.ndarray) -> list[tuple[int, int]]:
    """Maximal spans (first, last index) of at least STRAIGHT_SPAN consecutive points of ``pts`` (m, 2)
    mm in line (straight stretches of a curved run): STRAIGHT_SPAN each within 3 x ROW_NOISE_MM of
    the line through the others, grown both ways by the next points within twice that of the line
    through the span (one 2.5 mm onto a 100 mm radius arc stands 0.03 mm off)."""
    spans: list[tuple[int, int]] = []
    i, m, tol = 0, len(pts), 3 * ROW_NOISE_MM
    while i + STRAIGHT_SPAN <= m:
        j = i + STRAIGHT_SPAN - 1
        window = pts[i:j + 1]
        if any(_misfit(np.delete(window, q, axis=0), window[q:q + 1]) > tol for q in range(len(window))):
            i += 1
            continue
        j = _grow(pts[i:], 0, j - i, 2 * tol) + i
        lo = spans[-1][1] if spans else 0
        i = j - _grow(pts[lo:j + 1][::-1], 0, j - i, 2 * tol)
        spans.append((i, j))
        i = j
    return spans


def _grow(pts: np.ndarray, i: int, j: int, tol: float) -> int:
    """The span ``i``..``j`` of ``pts`` (m, 2) mm grown forwards by each next point within ``tol`` mm of
    the line through the span. Returns the new ``j``."""
    while j + 1 < len(pts) and _misfit(pts[i:j + 1], pts[j + 1:j + 2]) <= tol:
        j += 1
    return j


def _misfit(fit: np.ndarray, test: np.ndarray) -> float:
    """Largest distance (mm) of the points ``test`` (t, 2) mm from the least-squares line through ``fit``
    (m, 2) mm."""
    c = fit.mean(axis=0)
    return float(np.abs((test - c) @ np.linalg.svd(fit - c)[2][1]).max())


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
