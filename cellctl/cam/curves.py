"""SPLINE, ELLIPSE and spline-fit POLYLINE to biarcs within a chord tolerance (file units)."""

from __future__ import annotations

import numpy as np
from ezdxf import path as ezpath
from ezdxf.entities import DXFGraphic
from ezdxf.math import BSpline, Vec3

from cellctl.cam.biarc import fit_curve
from cellctl.cam.segments import Segments
from cellctl.cam.splinefit import SplineJob, fit_splines


def _smooth_spans(bs: BSpline) -> list[tuple[float, float]]:
    """Parameter intervals between knots of multiplicity >= degree (where the curve may have a kink)."""
    knots = np.asarray(bs.knots(), dtype=float)
    deg = bs.degree
    t0, t1 = float(knots[deg]), float(knots[len(knots) - deg - 1])
    uniq, counts = np.unique(np.round(knots, 12), return_counts=True)
    cuts = [float(u) for u, c in zip(uniq, counts) if c >= deg and t0 < u < t1]
    edges = [t0, *cuts, t1]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b - a > 1e-12]


def spline_jobs(bs: BSpline, src: int) -> list[SplineJob]:
    """The smooth spans of a B-spline (rational or not, any degree) as jobs for :func:`fit_splines`."""
    knots = np.asarray(bs.knots(), dtype=float)
    ctrl = np.array([(p.x, p.y) for p in bs.control_points], dtype=float).reshape(-1, 2)
    w = np.asarray(bs.weights(), dtype=float) if bs.is_rational else np.ones(len(ctrl))
    return [SplineJob(knots, ctrl, w, bs.degree, a, b, src) for a, b in _smooth_spans(bs)]


def bspline_segments(bs: BSpline, tol: float, src: int) -> Segments:
    """Biarcs (else chords) within ``tol`` of a B-spline (rational or not, any degree), projected to XY."""
    return fit_splines(spline_jobs(bs, src), tol)


def ellipse_segments(ent: DXFGraphic, tol: float, src: int) -> Segments:
    """Biarcs within ``tol`` of an ELLIPSE (full or elliptic arc, any extrusion), projected to XY."""
    ce = ent.construction_tool()
    c, major, minor = Vec3(ce.center), Vec3(ce.major_axis), Vec3(ce.minor_axis)
    t0 = float(ce.start_param)
    t1 = float(ce.end_param)
    if t1 <= t0 + 1e-12:
        t1 += 2 * np.pi

    def fn(ts: np.ndarray) -> np.ndarray:
        ct, st = np.cos(ts), np.sin(ts)
        return np.stack([c.x + major.x * ct + minor.x * st, c.y + major.y * ct + minor.y * st], axis=1)

    if abs(t1 - t0 - 2 * np.pi) < 1e-9:  # closed: fit in halves so start and end meet exactly
        m = 0.5 * (t0 + t1)
        return Segments.concat([fit_curve(fn, t0, m, tol, src), fit_curve(fn, m, t1, tol, src)])
    return fit_curve(fn, t0, t1, tol, src)


def polyline_spline_segments(ctrl: list[Vec3], smooth_type: int, closed: bool, tol: float, src: int) -> Segments:
    """A spline-fit POLYLINE given only by its control frame: quadratic (5) or cubic (6) open uniform B-spline."""
    order = 3 if smooth_type == 5 else 4
    pts = list(ctrl)
    if closed:
        pts = pts + pts[: order - 1]
    if len(pts) < order:
        order = len(pts)
    bs = BSpline(pts, order=order)
    return bspline_segments(bs, tol, src)


def path_segments(ent: DXFGraphic, tol: float, src: int) -> Segments:
    """Any entity ezdxf can make a path of, as chords within ``tol`` projected to XY."""
    pts = np.array([(v.x, v.y) for v in ezpath.make_path(ent).flattening(tol)], dtype=float).reshape(-1, 2)
    if len(pts) < 2:
        return Segments.empty()
    s, e = pts[:-1], pts[1:]
    keep = np.hypot(*(e - s).T) > 1e-12
    return Segments(s[keep], e[keep], np.zeros(int(keep.sum())), np.full(int(keep.sum()), src, dtype=np.int64))


__all__ = ["spline_jobs", "bspline_segments", "ellipse_segments", "polyline_spline_segments", "path_segments"]
