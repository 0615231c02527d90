"""Outlier rejection around the bundle adjustment, with re-estimated observation precisions.

Observations fall in groups (e.g. dots and control targets), each with its own precision
``sigma`` px, re-estimated after every solve from the group's residuals (1.4826 MAD): a simple
variance-component estimate, so the groups are weighted by what they really achieve. Each
round solves with a Huber loss, then keeps the observations — all of them, so one rejected while
the solution was still contaminated can return — whose residual is within ``k`` robust sigmas of
their group (never below ``floor_px``), until the kept set and the precisions settle or
``rounds`` is reached. Then points are pruned — a free point left with fewer than two observations is not
determined, and one that lost more than ``1 - keep_fraction`` of its observations, counted by
their weights (relative precisions ``rel``: 1 / rel^2), has no single consistent image (a dot cut
by an edge, partly hidden) — and a plain least-squares solve on what is kept gives the result.
By weight, so that a point whose few steeply seen images were rejected (an edge target beside the
rim, seen at 75 deg: 0.3-0.6 px off) keeps its consistent face-on ones: four of nine observations
lost by count, a quarter of its weight.

The robust spread of a group's residuals understates its error by the share the adjustment
absorbs — much of it for the control targets, which fix the cameras.  So on the kept
observations the groups' variance components are then estimated properly (Förstner's
estimate: ``sigma_g^2 <- sigma_g^2 * sum_g (r / sigma)^2 / sum_g redundancy``, the redundancy
numbers from :func:`cellctl.photogrammetry.precision.group_redundancy`), re-solving until they settle.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from cellctl.photogrammetry.ba import BAOptions, BAProblem, BAResult, solve
from cellctl.photogrammetry.precision import group_redundancy


@dataclass(frozen=True)
class RejectionSettings:
    """k: threshold in robust sigmas; floor_px: smallest threshold px; rounds: most solve/reject
    rounds; keep_fraction: a point keeping less than this fraction of its observations' weight is dropped;
    loss, loss_scale: the loss of the rejection rounds (scale in sigmas); max_iterations per solve;
    vce_rounds: most re-solves of the variance-component estimate (0: keep the robust spreads)."""

    k: float = 4.0
    floor_px: float = 0.08
    rounds: int = 6
    keep_fraction: float = 0.6
    loss: str = "huber"
    loss_scale: float = 3.0
    max_iterations: int = 60
    vce_rounds: int = 6


@dataclass
class RejectionResult:
    """The final solve, its problem (kept observations only) and the bookkeeping."""

    result: BAResult
    problem: BAProblem
    keep: np.ndarray            # (nobs,) bool over the input problem's observations
    sigma: np.ndarray           # (ngroups,) px, estimated precision of each group
    rounds: int
    rejected: int               # observations rejected as outliers
    dropped_points: int         # free points pruned (undetermined or unstable)
    unstable_points: int        # of which: lost too many observations


def robust_sigma(r: np.ndarray) -> float:
    """Robust standard deviation of residual coordinates px (1.4826 MAD about 0)."""
    return float(1.4826 * np.median(np.abs(r))) if r.size else 0.0


def _subset(prob: BAProblem, keep: np.ndarray, cams: np.ndarray, pts: np.ndarray, intr: np.ndarray,
            sigma_obs: np.ndarray) -> BAProblem:
    return replace(prob, cams=cams, points=pts, intrinsics=intr, obs_cam=np.asarray(prob.obs_cam)[keep],
                   obs_pt=np.asarray(prob.obs_pt)[keep], uv=np.asarray(prob.uv)[keep], obs_sigma=sigma_obs[keep])


def solve_with_rejection(prob: BAProblem, groups: np.ndarray | None = None,
                         settings: RejectionSettings = RejectionSettings()) -> RejectionResult:
    """Solve ``prob`` rejecting outliers; ``groups`` (nobs,) int labels observations with their own precision.

    ``prob.obs_sigma`` gives each observation's precision px (1 px if none). Within a group the
    observations keep their relative precisions ``obs_sigma / median``; the group's scale (its
    median precision, the variance component) is re-estimated from the residuals normalised by
    them, and an observation is kept when its residual is within ``k`` of its own sigma.
    The final precision of observation ``i`` is ``sigma[groups[i]] * rel[i]``.
    """
    s = settings
    n = len(prob.uv)
    groups = np.zeros(n, np.intp) if groups is None else np.asarray(groups, np.intp)
    ng = int(groups.max()) + 1 if n else 1
    start = np.ones(n) if prob.obs_sigma is None else np.asarray(prob.obs_sigma, float)
    sigma = np.array([float(np.median(start[groups == g])) if np.any(groups == g) else 1.0 for g in range(ng)])
    rel = start / sigma[groups]
    keep = np.ones(n, bool)
    cams, pts, intr = prob.cams, prob.points, prob.intrinsics
    rnd = 0
    for rnd in range(1, s.rounds + 1):
        res = solve(_subset(prob, keep, cams, pts, intr, sigma[groups] * rel),
                    BAOptions(loss=s.loss, loss_scale=s.loss_scale, max_iterations=s.max_iterations))
        cams, pts, intr = res.cams, res.points, res.intrinsics
        # residuals of every observation, so one rejected early (solution not yet clean) can return
        r_all = (prob.model.project(cams, intr, np.asarray(prob.obs_cam), pts[np.asarray(prob.obs_pt)]) - prob.uv) \
            / rel[:, None]
        new_sigma = sigma.copy()
        for k in range(ng):
            sel = keep & (groups == k)
            if sel.any():
                new_sigma[k] = max(robust_sigma(r_all[sel]), 1e-3)
        new_keep = np.linalg.norm(r_all, axis=1) <= np.maximum(s.k * new_sigma[groups], s.floor_px)
        settled = np.array_equal(new_keep, keep) and np.all(np.abs(new_sigma - sigma) <= 0.05 * sigma)
        keep, sigma = new_keep, new_sigma
        if settled:
            break
    rejected = int((~keep).sum())
    obs_pt = np.asarray(prob.obs_pt)
    npt = len(prob.points)
    fixed = np.zeros(npt, bool) if prob.fixed_points is None else np.asarray(prob.fixed_points, bool)
    counts = np.bincount(obs_pt[keep], minlength=npt)
    initial = np.bincount(obs_pt, minlength=npt)
    weight = 1.0 / rel ** 2                 # each observation's share of its point's information
    held = np.bincount(obs_pt[keep], weights=weight[keep], minlength=npt)
    unstable = ~fixed & (counts >= 2) & (held < s.keep_fraction * np.bincount(obs_pt, weights=weight, minlength=npt))
    lonely = ~fixed & (counts < 2) & (initial > 0)
    keep &= ~(unstable | lonely)[obs_pt]
    final = _subset(prob, keep, cams, pts, intr, sigma[groups] * rel)
    res = solve(final, BAOptions(loss="none", max_iterations=s.max_iterations))
    if s.vce_rounds > 0:
        final, res, sigma = variance_components(final, res, groups[keep], sigma, rel[keep], s)
    return RejectionResult(res, final, keep, sigma, rnd, rejected, int((unstable | lonely).sum()), int(unstable.sum()))


def variance_components(prob: BAProblem, res: BAResult, groups: np.ndarray, sigma: np.ndarray, rel: np.ndarray,
                        s: RejectionSettings = RejectionSettings(), min_redundancy: float = 4.0,
                        tol: float = 0.01) -> tuple[BAProblem, BAResult, np.ndarray]:
    """Förstner's variance-component estimate of the groups' precisions ``sigma`` px, re-solving.

    Observation i has precision ``sigma[groups[i]] * rel[i]``.  A group with less than
    ``min_redundancy`` keeps its precision.  Returns the last problem, its solution and the precisions.
    """
    sigma = np.asarray(sigma, float).copy()
    ng = len(sigma)
    for _ in range(s.vce_rounds):
        red = group_redundancy(prob, res, groups)
        v = res.residuals / np.asarray(prob.obs_sigma)[:, None]
        factor = np.ones(ng)
        for k in range(ng):
            sel = groups == k
            rk = float(red[k]) if k < len(red) else 0.0
            if rk >= min_redundancy:
                factor[k] = float(np.sum(v[sel] ** 2)) / rk
        sigma = np.maximum(sigma * np.sqrt(factor), 1e-4)
        prob = replace(prob, cams=res.cams, points=res.points, intrinsics=res.intrinsics, obs_sigma=sigma[groups] * rel)
        res = solve(prob, BAOptions(loss="none", max_iterations=s.max_iterations))
        if np.all(np.abs(factor - 1.0) <= tol):
            break
    return prob, res, sigma
