"""The surface continued beyond the measured points to the part's outline.

The dots (or the edge targets) stop short of the rim; :func:`fit_to_outline` fits the B-spline
(:mod:`.bspline`) with knots over the data and the outline, so that between the outer points and the
outline the surface continues as the part does, and lifts the outline (base-plate x, y) onto it.
Lengths mm.
"""

from __future__ import annotations

import numpy as np

from cellctl.errors import GeometryError
from cellctl.flatten.bspline import BSplineSurface, Prior, fit_bspline, penalised_fit


def lift_outline(surf: BSplineSurface, xy: np.ndarray, iterations: int = 8) -> np.ndarray:
    """Parameter points (k, 2) mm whose surface points lie over the given footprint points ``xy``
    (k, 2) mm (x, y of the base-plate frame, e.g. the part's outline as the operator gives it):
    Newton steps on S(u, v)[x, y] = xy with a finite-difference Jacobian."""
    target = np.asarray(xy, dtype=float).reshape(-1, 2)
    uvh = surf.frame.to_plane(np.column_stack([target, np.zeros(len(target))]))
    uv = uvh[:, :2].copy()

    def surface_xy(q: np.ndarray) -> np.ndarray:
        return surf.frame.from_plane(np.column_stack([q, surf.height(q[:, 0], q[:, 1])]))[:, :2]

    eps = 1e-3
    for _ in range(iterations):
        f0 = surface_xy(uv)
        r = target - f0
        if np.abs(r).max() < 1e-6:
            break
        ju = (surface_xy(uv + [eps, 0.0]) - f0) / eps
        jv = (surface_xy(uv + [0.0, eps]) - f0) / eps
        det = ju[:, 0] * jv[:, 1] - jv[:, 0] * ju[:, 1]
        det = np.where(np.abs(det) < 1e-9, 1e-9, det)
        uv += np.column_stack([(jv[:, 1] * r[:, 0] - jv[:, 0] * r[:, 1]) / det,
                               (-ju[:, 1] * r[:, 0] + ju[:, 0] * r[:, 1]) / det])
    return uv


#: control-point counts and penalty weights tried for the surface continued to an outline: alone, and
#: with the best-fit quadric as the prior shape (:mod:`.quadric`; a heavier penalty, it follows the part)
EXTEND_COEF = (8, 10, 12, 16, 20, 25, 30)
EXTEND_SMOOTHING = (1e-6, 1e-5)
PRIOR_COEF = (12, 16, 20, 25)
PRIOR_SMOOTHING = (1e-1, 10.0)
#: a candidate with the prior whose residual RMS over the points it was fitted to exceeds this x the
#: one without it (same control points) is not chosen: the prior is off the part and flattens the data
EXTEND_RMS_FACTOR = 1.25


def quadric_prior(points: np.ndarray, guess: BSplineSurface) -> Prior:
    """The best-fit quadric of ``points`` (n, 3) mm as a :data:`Prior` over ``guess``'s plane (the
    root nearest ``guess``; undefined where none lies within 5 mm, or 2 % of the points' extent)."""
    from cellctl.flatten.quadric import fit_quadric, quadric_heights

    quad = fit_quadric(points)
    reach = max(5.0, 0.02 * float(np.ptp(np.asarray(points, dtype=float), axis=0).max()))
    return lambda u, v: quadric_heights(quad, guess.frame, u, v, guess.height(u, v), reach)


def _band(u: np.ndarray, v: np.ndarray, outline_uv: np.ndarray) -> np.ndarray:
    """Points (mask) within twice the outline's distance beyond the data (its 90th percentile)."""
    import shapely

    to_outline = shapely.distance(shapely.points(u, v), shapely.LinearRing(outline_uv))
    hull = shapely.MultiPoint(np.column_stack([u, v])).convex_hull
    gap = np.where(shapely.contains_xy(hull, outline_uv[:, 0], outline_uv[:, 1]), 0.0,
                   shapely.distance(shapely.points(outline_uv), hull))
    return to_outline < 2.0 * max(float(np.percentile(gap, 90)), 1.0)


def fit_to_outline(points: np.ndarray, outline_xy: np.ndarray,
                   n_coef: tuple[int, int] | None = None) -> tuple[BSplineSurface, np.ndarray, str]:
    """A surface fitted to ``points`` (n, 3) mm that reaches the part's outline ``outline_xy`` (k, 2) mm
    (base-plate x, y): fitted once (control points by cross-validation), the outline lifted onto it,
    fitted again with knots over the data and the outline and a penalty on every third derivative,
    so that between the outer points and the outline the surface continues with its curvature; the
    outline lifted again. The penalty is either a light one on the surface, or a heavy one on its
    difference from the points' best-fit quadric (:func:`quadric_prior`), which continues a
    cylinder's or a cone's steep sides as they turn. Control-point count, penalty weight and prior
    (unless ``n_coef`` is given) are chosen by how well they extrapolate: fitted without the outer
    band of points as wide as the outline lies beyond the data (``g``, its 90th percentile; the
    quadric too), the continued surface is scored on that band (largest residual); fewer control
    points carry the curvature further, more follow the data closer; a prior that raises the
    residual RMS on the rest by more than :data:`EXTEND_RMS_FACTOR` is off the part. Fewer control
    points than the first fit's, and no prior: the data's count is restored where the data lies
    (:func:`_refined`). Returns (surface, outline parameter points (k, 2) mm, how it was continued:
    e.g. ``quadric prior 20x20 weight 10``, ``12x12 refined to 30x30``)."""
    first = fit_bspline(points, n_coef=n_coef)
    uv = lift_outline(first, outline_xy)
    p = np.asarray(points, dtype=float)
    uvh = first.frame.to_plane(p)
    u, v, h = uvh[:, 0], uvh[:, 1], uvh[:, 2]
    k0 = first.coef.shape[0]
    choices: list[tuple[tuple[int, int], float, bool]] = [(n_coef, 1e-5, False)] if n_coef is not None else [
        *(((k, k), sm, False) for k in sorted({*EXTEND_COEF, *PRIOR_COEF, k0}) if k <= k0 for sm in EXTEND_SMOOTHING),
        *(((k, k), sm, True) for k in PRIOR_COEF if k <= k0 for sm in PRIOR_SMOOTHING)]
    best = choices[0] if n_coef is not None else (first.coef.shape, 1e-5, False)  # when the band cannot be scored
    band = _band(u, v, uv)
    inner = ~band
    if len(choices) > 1 and band.sum() >= 16 and inner.sum() >= 64:
        prior = quadric_prior(p[inner], first)
        scores, rms = [], {}
        for (ku, kv), sm, with_prior in choices:
            try:
                s = penalised_fit(first.frame, u[inner], v[inner], h[inner], ku, kv, sm, extent=uv, order=3,
                                  prior=prior if with_prior else None)
            except GeometryError:
                s = None
            rms[ku, sm, with_prior] = np.inf if s is None else s.rms
            flattened = with_prior and rms[ku, sm, True] > EXTEND_RMS_FACTOR * rms[ku, 1e-5, False]
            scores.append(np.inf if s is None or flattened else
                          float(np.abs(s.height(u[band], v[band]) - h[band]).max()))
        best = choices[int(np.argmin(scores))]
    (ku, kv), sm, with_prior = best
    surf = penalised_fit(first.frame, u, v, h, ku, kv, sm, extent=uv, order=3,
                         prior=quadric_prior(p, first) if with_prior else None)
    how = f"quadric prior {ku}x{kv} weight {sm:g}" if with_prior else f"{ku}x{kv}"
    if not with_prior and ku < k0:
        surf = _refined(surf, uvh, uv, k0)
        how += f" refined to {k0}x{k0}"
    return surf, lift_outline(surf, outline_xy), how


#: the refined fit's grid of coarse-surface samples has at most about this many nodes (a coarser step on
#: large, densely measured parts)
REFINE_MAX_SAMPLES = 250_000


def _refined(coarse: BSplineSurface, uvh: np.ndarray, outline_uv: np.ndarray, k: int) -> BSplineSurface:
    """The data's own ``k x k`` control points where it is measured, ``coarse`` (fewer control points,
    chosen to extrapolate) where it is not: fitted to the points ``uvh`` (n, 3) mm plus samples of
    ``coarse`` on a grid of a quarter of the points' spacing (or coarser, :data:`REFINE_MAX_SAMPLES`),
    at every grid point inside the outline (widened by three steps) farther than that spacing from
    every point - the band beyond the data, and gaps inside it. A fine fit alone bends in the band with the outer points' noise; a coarse
    one misses detail inside (the sculpture's curvature step at x = 0: 0.074 mm at 12x12, 0.034 mm so)."""
    import shapely
    from scipy.spatial import cKDTree

    tree = cKDTree(uvh[:, :2])
    spacing = float(np.median(tree.query(uvh[:, :2], k=2)[0][:, 1]))
    (u0, v0), (u1, v1) = outline_uv.min(0), outline_uv.max(0)
    step = max(spacing / 4, float(np.sqrt((u1 - u0) * (v1 - v0) / REFINE_MAX_SAMPLES)))
    (u0, v0), (u1, v1) = (u0 - 3 * step, v0 - 3 * step), (u1 + 3 * step, v1 + 3 * step)
    gu, gv = (g.ravel() for g in np.meshgrid(np.arange(u0, u1, step), np.arange(v0, v1, step), indexing="ij"))
    zone = shapely.Polygon(outline_uv).buffer(3 * step)
    keep = shapely.contains_xy(zone, gu, gv) & (tree.query(np.column_stack([gu, gv]))[0] > spacing)
    gu, gv = gu[keep], gv[keep]
    u, v = np.concatenate([uvh[:, 0], gu]), np.concatenate([uvh[:, 1], gv])
    h = np.concatenate([uvh[:, 2], coarse.height(gu, gv)])
    surf = penalised_fit(coarse.frame, u, v, h, k, k, 1e-5, extent=outline_uv, order=3)
    res = surf.height(uvh[:, 0], uvh[:, 1]) - uvh[:, 2]      # the figures: over the measured points only
    return BSplineSurface(surf.frame, surf.tu, surf.tv, surf.coef, float(np.sqrt(np.mean(res ** 2))),
                          float(np.abs(res).max()))
