"""A pattern within a material stretch limit: the edges that exceed it (:func:`stretch_report`), the
surface cut until none does - darts, else pieces laid side by side (:func:`flatten_with_darts`, over
:mod:`cellctl.flatten.darts`) - and the cuts for the report (:func:`cuts_report`). Lengths mm, strain
as a fraction (``limit``) or % (report).
"""

from __future__ import annotations

import time

import numpy as np

from cellctl import progress
from cellctl.flatten.darts import propose_darts, split_to_limit
from cellctl.flatten.energy import Energy
from cellctl.flatten.flattening import Flattening, grain_arrow
from cellctl.flatten.grid_mesh import DEFAULT_ANGLE_WEIGHT, flatten_mesh
from cellctl.flatten.marks import arc_lengths, arc_position, path_length, seam_marks, tick_across
from cellctl.flatten.metrics import distortion_row
from cellctl.flatten.solve import SolveResult
from cellctl.flatten.topology import boundary_loops

#: darts are tried while the uncut pattern's maximum strain is at most this multiple of the stretch
#: limit (the 60 deg cap: 1.8x, 2-4 darts); beyond it the surface is split into pieces directly
DARTS_REACH = 5.0


def stretch_report(fl: Flattening, limit: float, worst: int = 5) -> dict:
    """Edges whose |strain| exceeds ``limit`` (fraction, e.g. 0.02): count, worst, and where (mm)."""
    strain = fl.energy.distance_strain(fl.flat)
    over = np.flatnonzero(np.abs(strain) > limit)
    order = over[np.argsort(-np.abs(strain[over]))][:worst]
    e = fl.energy.edges
    where = [{"edge": [int(e[k, 0]), int(e[k, 1])], "strain_pct": float(strain[k] * 100),
              "excess_pct": float((abs(strain[k]) - limit) * 100),
              "at_3d_mm": ((fl.vertices[e[k, 0]] + fl.vertices[e[k, 1]]) / 2).round(3).tolist(),
              "at_flat_mm": ((fl.flat[e[k, 0]] + fl.flat[e[k, 1]]) / 2).round(3).tolist()} for k in order]
    return {"limit_pct": limit * 100, "edges_over": int(len(over)), "edges_total": int(len(strain)),
            "max_strain_pct": float(np.abs(strain).max() * 100), "exceeded": bool(len(over)), "worst": where}


def flatten_with_darts(fl: Flattening, limit: float, max_darts: int = 24, max_pieces: int = 32,
                       angle_weight: float | None = DEFAULT_ANGLE_WEIGHT) -> tuple[Flattening, dict]:
    """Cut ``fl``'s surface until no edge strains more than ``limit`` (fraction), see
    :mod:`cellctl.flatten.darts`: greedy darts from the boundary first (one piece); if they do not get
    there, seams that split it into pieces (recursive bisection), whichever is within the limit with
    the least cut length, else the lower maximum strain. Each cut mesh or piece is flattened as a
    general mesh (distance first: ``angle_weight`` 0.05 by default, the limit being on distance).
    Returns the flattening of the result - for pieces one mesh of all pieces laid side by side (its
    ``outline`` the first piece's, ``cuts`` the others'), marks the matching seam ticks plus the grain
    arrow - and the cut record for the report (:func:`cuts_report`)."""
    def lay(v: np.ndarray, f: np.ndarray) -> Flattening:
        with progress.silenced():          # trial layouts: their rows are not the pattern's Table 2
            return flatten_mesh(v, f, angle_weight)

    def strains(g: Flattening) -> tuple[np.ndarray, np.ndarray]:
        return g.energy.edges, g.energy.distance_strain(g.flat)

    def max_strain(g: Flattening) -> float:
        return float(np.abs(strains(g)[1]).max())

    first = lay(fl.vertices, fl.faces) if fl.kind != "mesh" else fl
    v0 = fl.vertices
    t0 = time.perf_counter()
    uncut = max_strain(first)
    # darts relieve a few times the limit; far beyond it (a hemisphere: 23x) only seams will do
    darts = max_darts if uncut <= DARTS_REACH * limit else 0
    res = propose_darts(v0, fl.faces, limit, lay, strains, max_darts=darts, first=first)
    out: Flattening = res.flattening
    worst = max_strain(out)
    record = {"method": "darts from the boundary (greedy, shortest first)", "pieces": 1,
              "cuts": [{"kind": "dart", "length_mm": d.length_mm, "mouth_3d_mm": v0[d.path[0]].round(3).tolist(),
                        "tip_3d_mm": v0[d.path[-1]].round(3).tolist(), "path_vertices": d.path} for d in res.darts],
              "history": res.history, "piece_max_strain_pct": [worst * 100]}
    if worst > limit:
        pcs = split_to_limit(v0, fl.faces, limit, lay, strains, max_pieces=max_pieces, first=first)
        if pcs.max_strain < worst:
            out = _lay_out_pieces(fl, pcs)
            record = {"method": "seams splitting the surface into pieces (recursive bisection)",
                      "pieces": len(pcs.faces),
                      "cuts": [{"kind": "seam", "length_mm": path_length(v0, sm),
                                "from_3d_mm": v0[sm[0]].round(3).tolist(), "to_3d_mm": v0[sm[-1]].round(3).tolist(),
                                "path_vertices": sm} for sm in pcs.seams],
                      "history": res.history + pcs.history,
                      "piece_max_strain_pct": [max_strain(g) * 100 for g in pcs.flattenings],
                      "piece_vertices": [vs.tolist() for vs in pcs.vertex_sets]}
    elif res.darts:
        ext = float(np.linalg.norm(out.flat.max(0) - out.flat.min(0)))
        for d in res.darts:
            out.marks += seam_marks(out.flat, res.vertices, res.origin, d, spacing=d.length_mm / 4, tick=0.01 * ext)
    if record["cuts"]:
        out.notes.append(f"{len(record['cuts'])} {record['cuts'][0]['kind']}(s) cut to keep every edge within the "
                         f"{limit * 100:g} % stretch limit ({record['pieces']} piece(s)); seam ticks on MARK")
    out.seconds = fl.seconds + time.perf_counter() - t0
    return out, record


def _lay_out_pieces(fl: Flattening, pcs) -> Flattening:
    """All pieces in one flattening: side by side along +x (gap 5 % of the largest), ticks across
    every seam edge at the same 3D arc length on both pieces it borders."""
    v0 = fl.vertices
    verts, faces, flats, loops = [], [], [], []
    gap = 0.05 * max(float(np.ptp(g.flat, axis=0).max()) for g in pcs.flattenings)
    x_at, base = 0.0, 0
    where: dict[int, list[tuple[int, int]]] = {}          # uncut vertex -> (piece, global index)
    for k, (vs, pf, g) in enumerate(zip(pcs.vertex_sets, pcs.faces, pcs.flattenings)):
        q = g.flat - g.flat.min(0) + [x_at, 0.0]
        x_at = float(q[:, 0].max()) + gap
        verts.append(v0[vs])
        faces.append(pf + base)
        flats.append(q)
        loops.append(q[boundary_loops(pf)[0]])
        for j, u in enumerate(vs):
            where.setdefault(int(u), []).append((k, base + j))
        base += len(vs)
    v, f, x = np.vstack(verts), np.vstack(faces), np.vstack(flats)
    energy = Energy.build(v, f, w_angle=DEFAULT_ANGLE_WEIGHT, log_strain=True)
    piece_of = np.concatenate([np.full(len(vs), k) for k, vs in enumerate(pcs.vertex_sets)])
    edge_set = {tuple(e) for e in energy.edges.tolist()}
    marks = []
    tick = 0.01 * float(np.ptp(x, axis=0).max())
    for seam in pcs.seams:
        s3 = arc_lengths(v0, seam)
        for s in np.linspace(0.0, s3[-1], 6)[1:-1]:
            i, t = arc_position(s3, s)
            for ka, ga in where[seam[i]]:
                for kb, gb in where[seam[i + 1]]:
                    if ka == kb and tuple(sorted((ga, gb))) in edge_set and piece_of[ga] == ka:
                        marks.append(tick_across(x[ga], x[gb], t, tick))
    res = SolveResult(x=x, rows=[distortion_row(energy, x, 0)])
    out = Flattening(v, f, x, energy, res, "pieces", f"{len(pcs.faces)} pieces", loops[0], marks,
                     grain_arrow(flats[0], np.array([1.0, 0.0])), weights=fl.weights)
    out.cuts = loops[1:]
    return out


def cuts_report(before: Flattening, after: Flattening, record: dict, limit: float) -> dict:
    """The cuts and the distortion before and after them, for the report (mm, %)."""
    def figures(g: Flattening) -> dict:
        s = np.abs(g.energy.distance_strain(g.flat)) * 100
        return {"dist_mean_pct": float(s.mean()), "dist_max_pct": float(s.max()),
                "edges_over_limit": int((s > limit * 100).sum()), "vertices": int(len(g.vertices))}

    return {"limit_pct": limit * 100, **{k: v for k, v in record.items() if k not in ("history",)},
            "before": figures(before), "after": figures(after),
            "within_limit": bool(np.abs(after.energy.distance_strain(after.flat)).max() <= limit),
            "total_cut_length_mm": float(sum(c["length_mm"] for c in record["cuts"])),
            "history": record["history"]}
