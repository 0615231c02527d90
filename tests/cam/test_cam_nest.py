"""Nesting by true containment (``contours.nest``), property-tested on generated nestings.

The generator lays out a random forest of rectangles (parts with holes with islands with holes ...,
any depth), children touching their parent's edge or each other, coincident copies of contours,
all handed over in a random order. The expected roles, parents and parts come from the generator's
tree, not from the code under test.
"""

from __future__ import annotations

import numpy as np
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cellctl.cam.contours import Contour, nest
from cellctl.cam.segments import Segments

# a node is the list of its children
trees = st.recursive(st.just([]), lambda kids: st.lists(kids, min_size=0, max_size=3), max_leaves=12)


def _rect(x0: float, y0: float, x1: float, y1: float) -> Contour:
    p = np.array([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], dtype=float)
    seg = Segments(p, np.roll(p, -1, axis=0), np.zeros(4), np.zeros(4, dtype=np.int64))
    return Contour(seg, (x1 - x0) * (y1 - y0), shapely.box(x0, y0, x1, y1))


def _layout(node: list, box: tuple[float, float, float, float], depth: int, parent: int,
            touch: bool, out: list[tuple[tuple[float, float, float, float], int, int]]) -> None:
    out.append((box, depth, parent))
    me = len(out) - 1
    if not node:
        return
    x0, y0, x1, y1 = box
    w, h = (x1 - x0) / len(node), y1 - y0
    for i, child in enumerate(node):
        gap = 0.0 if touch else 0.1 * w          # touching: siblings share edges, the first one the parent's
        cx0 = x0 + i * w + (gap if i or not touch else 0.0)
        cx1 = x0 + (i + 1) * w - gap
        cy0, cy1 = y0 + (0.0 if touch else 0.1 * h), y1 - 0.1 * h
        if touch and len(node) == 1:
            cx1 = x1 - 0.2 * w                   # an only child touching the parent's left and bottom edges
        _layout(child, (cx0, cy0, cx1, cy1), depth + 1, me, touch, out)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(forest=st.lists(trees, min_size=1, max_size=4), touch=st.booleans(), data=st.data())
def test_nest_matches_the_generated_tree(forest, touch, data):
    spec: list[tuple[tuple[float, float, float, float], int, int]] = []
    for k, tree in enumerate(forest):
        _layout(tree, (k * 1000.0, 0.0, k * 1000.0 + 900.0, 900.0), 0, -1, touch, spec)
    copies = data.draw(st.lists(st.integers(0, len(spec) - 1), max_size=2, unique=True))
    truth = list(range(len(spec))) + copies          # generated index of every contour handed over
    order = data.draw(st.permutations(range(len(truth))))
    contours = [_rect(*spec[truth[i]][0]) for i in order]
    gen = [truth[i] for i in order]                  # contour k is a copy of generated node gen[k]
    parts = nest(contours)

    seen = sorted(i for p in parts for i in (p.outer, *p.holes))
    assert seen == list(range(len(contours)))       # every contour in exactly one part
    for k, c in enumerate(contours):
        _, depth, parent = spec[gen[k]]
        assert c.role == ("outer" if depth % 2 == 0 else "hole")
        assert (gen[c.parent] if c.parent >= 0 else -1) == parent
        if c.role == "hole":
            assert gen[parts[c.part].outer] == parent
            assert k in parts[c.part].holes
        else:
            assert parts[c.part].outer == k


def test_nest_of_contours_that_cross_does_not_nest_them():
    a, b = _rect(0, 0, 10, 10), _rect(5, 5, 15, 15)
    inner = _rect(6, 6, 9, 9)                        # inside both: its parent is the smaller container
    parts = nest([a, b, inner])
    assert [c.role for c in (a, b, inner)] == ["outer", "outer", "hole"]
    assert len(parts) == 2 and inner.parent in (0, 1)
