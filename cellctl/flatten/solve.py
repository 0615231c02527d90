"""Energy minimisation: damped Gauss-Newton (Levenberg-Marquardt) on scipy.sparse.

Each step solves ``(J^T J + mu * D) dx = -J^T r`` (sparse LU, then CG preconditioned by that LU for
the following steps) with the analytic sparse Jacobian of
:class:`~cellctl.flatten.energy.Energy`; ``D`` is the diagonal of ``J^T J`` (plus a floor, which also
fixes the free rigid motion). The step is first cut to 90 % of the largest fold-free length (the
first root of any triangle's signed-area quadratic along it), then halved until the energy drops (up
to ``backtracks`` times); failing that the step is rejected and the damping raised. So a fold-free
start stays fold-free.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from cellctl.errors import GeometryError
from cellctl.flatten.energy import Energy
from cellctl.flatten.metrics import DistortionRow, distortion_row
from cellctl.progress import report as report_progress


@dataclass(frozen=True)
class SolveOptions:
    """Stopping rules: at most ``max_iter`` accepted steps; stop when the relative energy decrease of a
    step falls below ``ftol`` or the energy below ``cost_floor`` (an exact development); ``max_rejects``
    consecutive rejected steps end the run. ``mu0`` the initial damping, ``backtracks`` the step
    halvings tried before a step is rejected. ``cg_give_up``: see :class:`LaggedSolver` (``give_up``).

    ``never_worse`` (automatic weights): ``"total"`` - the result's Table-2 total (mean distance +
    mean angle, %) must not exceed the start's; ``"both"`` - neither mean may exceed its start value.
    While the current layout breaks that rule the angle weight is multiplied by ``weight_factor`` (up
    to ``max_weight``) and the minimisation goes on; while the steps stall (the Table-2 total moves by
    less than 0.1 % per step) the k-th raise in a row multiplies it by ``weight_factor ** k`` (x1.5,
    x2.25, x3.4, ...), so a weight far too small is left in a few steps; a run that ends breaking the
    rule returns the last layout that kept it (the start at worst)."""

    max_iter: int = 30
    ftol: float = 1e-4
    cost_floor: float = 1e-24
    mu0: float = 1e-6
    max_rejects: int = 8
    backtracks: int = 10
    never_worse: str | None = None
    weight_factor: float = 1.5
    max_weight: float = 1e3
    cg_give_up: int = 0


@dataclass
class SolveResult:
    """Final layout (n, 2) mm and the Table-2 rows (row 0 = the initial layout)."""

    x: np.ndarray
    rows: list[DistortionRow] = field(default_factory=list)
    rejected_steps: int = 0
    fold_rejections: int = 0
    factorisations: int = 0
    angle_weight: float = 0.0
    weight_raises: int = 0
    reverted: bool = False


class LaggedSolver:
    """Solves the damped normal equations: a sparse LU factorisation, reused as the preconditioner
    of conjugate gradients for later systems (the Jacobian changes little from step to step) and
    refreshed only when CG does not converge in ``max_cg`` iterations (``max_cg = 0``: factor every
    system). With ``give_up`` > 0, after that many failed CG attempts in a row the systems are factored
    directly (general meshes: there the matrix changes too much between steps for the lagged factor,
    and each failed attempt cost about as much as a factorisation on bff_face; on grids CG fails now
    and then and works again later, so they keep trying: 0)."""

    def __init__(self, ordering: np.ndarray | None = None, rtol: float = 1e-6, max_cg: int = 8,
                 give_up: int = 0) -> None:
        self.lu: spla.SuperLU | None = None
        self.give_up = give_up
        self.cg_failures = 0
        self.perm = ordering
        self.rtol = rtol
        self.max_cg = max_cg
        self.factorisations = 0

    def _lu_solve(self, b: np.ndarray) -> np.ndarray:
        assert self.lu is not None
        if self.perm is None:
            return self.lu.solve(b)
        out = np.empty_like(b)
        out[self.perm] = self.lu.solve(b[self.perm])
        return out

    def solve(self, a: sp.csc_matrix, b: np.ndarray) -> np.ndarray:
        if self.lu is not None and self.max_cg > 0 and (self.give_up <= 0 or self.cg_failures < self.give_up):
            pre = spla.LinearOperator(a.shape, matvec=self._lu_solve, dtype=float)
            x, info = spla.cg(a, b, x0=self._lu_solve(b), rtol=self.rtol, maxiter=self.max_cg, M=pre)
            if info == 0 and np.all(np.isfinite(x)):
                self.cg_failures = 0
                return x
            self.cg_failures += 1
        try:
            if self.perm is None:
                self.lu = spla.splu(a, permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True})
            else:
                self.lu = spla.splu(a[self.perm][:, self.perm].tocsc(), permc_spec="NATURAL",
                                    options={"SymmetricMode": True})
        except RuntimeError as err:  # exactly singular despite damping
            raise GeometryError(f"flattening: normal equations singular ({err})") from err
        self.factorisations += 1
        return self._lu_solve(b)


def grid_nested_dissection(n_u: int, n_v: int, leaf: int = 8, width: int = 2) -> np.ndarray:
    """Nested-dissection elimination order of the 2 * n_u * n_v unknowns of a grid layout.

    The grid is cut recursively across its longer side along ``width`` adjacent grid lines (a
    separator: the edge and corner-angle terms couple only nodes of one quad, the curve-turning term
    nodes two apart along a curve, so two lines separate the halves), the two halves ordered first
    and the separator last; both coordinates of a node stay together. Less fill than minimum degree
    on large grids.
    """
    idx = np.arange(n_u * n_v).reshape(n_u, n_v)
    parts: list[np.ndarray] = []
    stack: list[tuple[int, int, int, int, bool]] = [(0, n_u, 0, n_v, False)]
    while stack:                       # iterative post-order: halves first, then the separator
        i0, i1, j0, j1, emit_sep = stack.pop()
        if emit_sep:
            if i1 - i0 >= j1 - j0:
                m = (i0 + i1) // 2
                parts.append(idx[m:m + width, j0:j1].ravel())
            else:
                m = (j0 + j1) // 2
                parts.append(idx[i0:i1, m:m + width].ravel())
            continue
        if (i1 - i0) * (j1 - j0) <= leaf * leaf or min(i1 - i0, j1 - j0) < 2 * width + 1:
            parts.append(idx[i0:i1, j0:j1].ravel())
            continue
        stack.append((i0, i1, j0, j1, True))
        if i1 - i0 >= j1 - j0:
            m = (i0 + i1) // 2
            stack += [(m + width, i1, j0, j1, False), (i0, m, j0, j1, False)]
        else:
            m = (j0 + j1) // 2
            stack += [(i0, i1, m + width, j1, False), (i0, i1, j0, m, False)]
    nodes = np.concatenate(parts)
    return np.stack([2 * nodes, 2 * nodes + 1], 1).ravel()


def max_fold_free_step(faces: np.ndarray, x: np.ndarray, dx: np.ndarray) -> float:
    """Largest ``t`` in (0, inf] such that no triangle of ``x + s * dx`` (mm) is folded for s < t.

    Twice a triangle's signed area along the step is ``c + b s + a s^2``; the first positive root
    over all triangles bounds the step (Smith & Schaefer's locally injective line search).
    """
    ia, ib, ic = faces[:, 0], faces[:, 1], faces[:, 2]
    e1, e2 = x[ib] - x[ia], x[ic] - x[ia]
    d1, d2 = dx[ib] - dx[ia], dx[ic] - dx[ia]

    def cross(p: np.ndarray, q: np.ndarray) -> np.ndarray:
        return p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]

    c = cross(e1, e2)
    b = cross(e1, d2) + cross(d1, e2)
    a = cross(d1, d2)
    t = np.full(len(faces), np.inf)
    lin = np.abs(a) <= 1e-14 * (np.abs(b) + np.abs(c) + 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        tl = -c / b
        t = np.where(lin & (tl > 0), tl, t)
        disc = b * b - 4 * a * c
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        q = -0.5 * (b + np.where(b >= 0, sq, -sq))              # stable roots: q / a and c / q
        r1 = q / a
        r2 = c / q
    for r in (r1, r2):
        ok = ~lin & (disc >= 0) & (r > 0)
        t = np.where(ok, np.minimum(t, r), t)
    return float(t.min()) if len(t) else np.inf


def _keeps(rule: str | None, row: DistortionRow, first: DistortionRow) -> bool:
    if rule is None:
        return True
    if rule == "both":
        return row.dist_mean <= first.dist_mean and row.angle_mean <= first.angle_mean
    return row.total <= first.total


def minimise(energy: Energy, x0: np.ndarray, options: SolveOptions = SolveOptions(),
             ordering: np.ndarray | None = None) -> SolveResult:
    """Minimise ``energy`` from the fold-free layout ``x0`` (n, 2) mm; never accepts a fold.

    ``ordering``: an elimination order of the 2n unknowns for the sparse factorisation (e.g. the
    grid's nested dissection, :func:`grid_nested_dissection`); default SuperLU's minimum degree.
    With ``options.never_worse`` the angle weight adapts (see :class:`SolveOptions`); the weight
    used at each row is in the row, the final one in ``angle_weight``.
    """
    x = np.array(x0, dtype=float)
    flipped = energy.flipped(x)
    if len(flipped):
        raise GeometryError(f"flattening: the start layout has {len(flipped)} folded triangles "
                            f"(first: face {int(flipped[0])})")
    first = distortion_row(energy, x, 0)
    out = SolveResult(x=x, rows=[first])
    kept_x, kept_row = x, first
    r = energy.residuals(x)
    cost = energy.cost(x)
    mu = options.mu0
    linear = LaggedSolver(ordering, give_up=options.cg_give_up)
    rejects = 0
    raises_in_row = 0
    it = 0
    while it < options.max_iter and cost > options.cost_floor:
        j = energy.jacobian(x)
        jt = j.T.tocsr()
        a = (jt @ j).tocsc()
        g = jt @ r
        diag = a.diagonal()
        floor = 1e-9 * max(float(diag.mean()), 1e-300)
        damp = sp.diags(np.maximum(diag, floor))
        while True:
            dx = linear.solve((a + mu * damp).tocsc(), -g).reshape(-1, 2)
            accepted = False
            alpha = min(1.0, 0.9 * max_fold_free_step(energy.faces, x, dx))
            for _ in range(options.backtracks + 1):       # shorten the step until the energy drops
                xn = x + alpha * dx
                if len(energy.flipped(xn)):                 # only from round-off at the fold limit
                    out.fold_rejections += 1
                    alpha *= 0.5
                    continue
                rn = energy.residuals(xn)
                cn = 0.5 * float(np.einsum("i,i->", rn, rn))
                if cn < cost:
                    accepted = True
                    break
                alpha *= 0.5
            if accepted:
                break
            out.rejected_steps += 1
            rejects += 1
            mu *= 10.0
            if rejects > options.max_rejects:
                break
        if not accepted:
            break
        rejects = 0
        it += 1
        decrease = (cost - cn) / cost
        x, r, cost = xn, rn, cn
        mu = max(mu / 10.0, 1e-12)
        row = distortion_row(energy, x, it)
        out.rows.append(row)
        report_progress("flatten", **row.as_dict(), max_iter=options.max_iter)
        if _keeps(options.never_worse, row, first):
            kept_x, kept_row = x, row
            raises_in_row = 0
        elif energy.w_angle * options.weight_factor <= options.max_weight:
            prev = out.rows[-2]
            stalled = abs(row.total - prev.total) <= 1e-3 * max(prev.total, 1e-300)
            raises_in_row = raises_in_row + 1 if stalled else 1
            factor = options.weight_factor ** raises_in_row
            energy = replace(energy, w_angle=min(energy.w_angle * factor, options.max_weight))
            r = energy.residuals(x)
            cost = energy.cost(x)
            out.weight_raises += 1
            continue
        if decrease < options.ftol:
            break
    if kept_row is not out.rows[-1]:                 # the run ended breaking the rule: back to the last good
        x = kept_x
        out.rows.append(replace(kept_row, iteration=it + 1, cost=energy.cost(x), w_angle=float(energy.w_angle)))
        report_progress("flatten", **out.rows[-1].as_dict(), max_iter=options.max_iter)
        out.reverted = True
    out.x = x
    out.angle_weight = float(np.mean(energy.w_angle))
    out.factorisations = linear.factorisations
    return out

