"""Travel ordering: precedence always kept, 2-opt never worse than its nearest-neighbour start."""

from __future__ import annotations

import numpy as np
import pytest

from cellctl.cam import CamOptions, plan_job
from cellctl.cam.ordering import Item, check_precedence, nearest_neighbour, plan_tour, travel_length


@pytest.mark.parametrize("seed", range(6))
def test_random_items_precedence_and_improvement(seed):
    rng = np.random.default_rng(seed)
    n = 60
    items = []
    for i in range(n):
        c = rng.uniform(0, 500, 2)
        k = int(rng.integers(1, 6))
        cands = c + rng.normal(0, 10, (k, 2))
        closed = rng.random() > 0.2 or k < 2
        after = int(rng.integers(i + 1, n)) if (i < n - 1 and rng.random() < 0.4 and closed) else -1
        items.append(Item(cands if closed else cands[:2], closed, after))
    start = np.zeros(2)
    nn = nearest_neighbour(items, start)
    tour = plan_tour(items, (0.0, 0.0))
    assert sorted(tour.order) == list(range(n))
    assert check_precedence(items, nn.order) and check_precedence(items, tour.order)
    assert tour.travel <= nn.travel + 1e-9
    assert tour.travel == pytest.approx(travel_length(items, tour.order, tour.choice, start))
    fixed = nearest_neighbour(items, start, fixed_start=True)
    assert check_precedence(items, fixed.order)


def test_islands_inside_holes_are_cut_inside_out(tmp_path, h, table):
    def build(doc):
        msp = doc.modelspace()
        for x, s in ((0, 100), (20, 60), (40, 20)):  # outer, hole, island
            msp.add_lwpolyline([(x, x), (x + s, x), (x + s, x + s), (x, x + s)], close=True)
        msp.add_circle((50, 50), 4)                  # a hole in the island
    res = plan_job(str(h.make_dxf(tmp_path / "nest.dxf", build)), table, CamOptions(kerf=0.5, place="lower-left"))
    from cellctl.cam.segments import bounds
    assert [c.role for c in res.cuts] == ["hole", "outer", "hole", "outer"]
    widths = [bounds(c.path)[2] - bounds(c.path)[0] for c in res.cuts]
    assert widths == pytest.approx([7.5, 20.5, 59.5, 100.5], abs=0.02)
    assert res.stats["parts"] == 2 and res.stats["holes"] == 2
