"""Layer -> operation mapping: ``cut`` (compensated contours, the default), ``mark`` (scribe/engrave the
geometry as drawn, open or closed, no kerf, no leads, before any cut) and ``ignore``. Lengths mm."""

from __future__ import annotations

import numpy as np

from cellctl.cam.chaining import chain
from cellctl.cam.ordering import Item, plan_tour
from cellctl.cam.segments import Segments, Source
from cellctl.cam.tolerances import Tolerances
from cellctl.cam.toolpath import Cut, candidates, rotate_to
from cellctl.errors import ConfigError

OPERATIONS = ("cut", "mark", "ignore")


def parse_layer_ops(text: str | None) -> tuple[tuple[str, str], ...]:
    """``"MARK=mark,DIM=ignore"`` -> (("MARK", "mark"), ("DIM", "ignore")); ConfigError on a bad item."""
    if not text:
        return ()
    out = []
    for item in text.split(","):
        if not item.strip():
            continue
        name, sep, op = item.partition("=")
        if not sep or not name.strip() or op.strip().lower() not in OPERATIONS:
            raise ConfigError(f"--layer-op: '{item.strip()}' is not LAYER=OP with OP one of {', '.join(OPERATIONS)}")
        out.append((name.strip(), op.strip().lower()))
    return tuple(out)


def split_by_operation(seg: Segments, points: np.ndarray, point_src: np.ndarray, sources: list[Source],
                       layer_ops: tuple[tuple[str, str], ...]) -> tuple[Segments, Segments, np.ndarray, np.ndarray]:
    """(segments to cut, segments to mark, points, their sources) after the layer mapping."""
    if not layer_ops:
        return seg, Segments.empty(), points, point_src
    ops = {name.lower(): op for name, op in layer_ops}
    op_of = np.array([ops.get(s.layer.lower(), "cut") for s in sources] or ["cut"])
    seg_op = op_of[seg.src] if len(seg) else np.zeros(0, dtype=op_of.dtype)
    keep_pt = op_of[point_src] != "ignore" if len(point_src) else np.zeros(0, dtype=bool)
    return (seg.take(np.nonzero(seg_op == "cut")[0]), seg.take(np.nonzero(seg_op == "mark")[0]),
            points[keep_pt], point_src[keep_pt])


def plan_marks(seg: Segments, tol: Tolerances, start: tuple[float, float] = (0.0, 0.0)
               ) -> tuple[list[Cut], tuple[float, float]]:
    """Mark paths in a short travel order from ``start``; returns them and where the tool ends (mm)."""
    if len(seg) == 0:
        return [], start
    chains, _ = chain(seg, tol)
    items = [Item(candidates(c.seg), True) if c.closed else Item(np.array([c.seg.start[0], c.seg.end[-1]]), False)
             for c in chains]
    tour = plan_tour(items, start, budget_s=0.5)
    cuts = []
    end = np.asarray(start, dtype=float)
    for i in tour.order:
        c = chains[i]
        if c.closed:
            path = rotate_to(c.seg, tour.choice[i])
        else:
            path = c.seg.reversed() if tour.choice[i] == 1 else c.seg
        cuts.append(Cut("mark", -1, path, src=int(path.src[0])))
        end = path.end[-1]
    return cuts, (float(end[0]), float(end[1]))


__all__ = ["OPERATIONS", "parse_layer_ops", "split_by_operation", "plan_marks"]
