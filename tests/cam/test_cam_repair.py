"""Repair instead of refusal: self-intersecting outlines split, overlapping block copies cut as their
union, coincident outlines cut once, area-less linework cut as drawn. Expected lengths are analytic."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from cellctl.cam import CamOptions, Tolerances, plan_job
from cellctl.cam.chaining import Chain
from cellctl.cam.contours import Repairs, build_contours
from cellctl.cam.segments import Segments, Source

OPT = dict(place="lower-left", lead="none", kerf=0.0)


def test_overlapping_block_copies_are_cut_as_their_union(tmp_path, h, table):
    def build(doc):
        blk = doc.blocks.new("PART")
        blk.add_lwpolyline([(0, 0), (20, 0), (20, 10), (0, 10)], close=True)
        blk.add_circle((5, 5), 2)
        doc.modelspace().add_blockref("PART", (0, 0))
        doc.modelspace().add_blockref("PART", (10, 5))   # overlaps the first copy
    res = plan_job(str(h.make_dxf(tmp_path / "copies.dxf", build)), table, CamOptions(**OPT))
    # union outline 30 x 15 staircase (perimeter 90); the first copy's hole stays; the second copy's hole
    # at (15, 10) is half filled by the first copy: a half disc (half circle + 4 mm chord) is left
    assert (res.stats["parts"], res.stats["holes"]) == (1, 2)
    assert res.stats["cut_length_mm"] == pytest.approx(90 + 2 * math.pi * 2 + math.pi * 2 + 4, rel=1e-4)
    assert any("overlapping contours of 2 part(s)" in w and "INSERT/" in w for w in res.warnings)
    assert res.stats["repair_summary"].startswith("repaired: ")


def test_pentagram_is_cut_as_its_star_outline(tmp_path, h, table):
    big_r = 30.0
    tips = [(50 + big_r * math.cos(math.radians(90 + 144 * k)), 50 + big_r * math.sin(math.radians(90 + 144 * k)))
            for k in range(5)]
    res = plan_job(str(h.make_dxf(tmp_path / "star.dxf", lambda doc: doc.modelspace().add_lwpolyline(
        tips, close=True))), table, CamOptions(**OPT))
    small_r = big_r * math.cos(math.radians(72)) / math.cos(math.radians(36))
    edge = math.sqrt(big_r ** 2 + small_r ** 2 - 2 * big_r * small_r * math.cos(math.radians(36)))
    assert (res.stats["parts"], res.stats["holes"]) == (1, 0)
    assert res.stats["cut_length_mm"] == pytest.approx(10 * edge, rel=1e-6)
    assert any("self-intersecting contour" in w and "LWPOLYLINE #" in w for w in res.warnings)


def test_coincident_outlines_are_cut_once(tmp_path, h, table):
    def build(doc):
        msp = doc.modelspace()
        msp.add_circle((50, 50), 10)
        n = 200  # a polygon on the same circle: within 0.0013 mm of it
        msp.add_lwpolyline([(50 + 10 * math.cos(2 * math.pi * k / n), 50 + 10 * math.sin(2 * math.pi * k / n))
                            for k in range(n)], close=True)
    res = plan_job(str(h.make_dxf(tmp_path / "twice.dxf", build)), table, CamOptions(**OPT))
    assert res.stats["cuts"] == 1 and res.stats["parts"] == 1
    assert any("coincident contours" in w for w in res.warnings)


def test_linework_enclosing_no_area_is_cut_as_drawn():
    # a square whose ring runs up a 10 mm spike and back down a different vertex (one closed chain)
    p = np.array([(0, 0), (10, 0), (10, 10), (6, 10), (6, 20), (6, 15), (6.0, 10.0 + 1e-12), (0, 10)], float)
    q = np.roll(p, -1, axis=0)
    ch = Chain(Segments(p, q, np.zeros(len(p)), np.zeros(len(p), dtype=np.int64)), True)
    fixed = Repairs()
    cs = build_contours([ch], [Source("2A", "LWPOLYLINE", "CUT")], 0.01, "spike.dxf", fixed)
    assert len(cs) == 1 and cs[0].area == pytest.approx(100)
    assert sum(float(np.hypot(*(s.end - s.start).T).sum()) for s in fixed.as_drawn) == pytest.approx(10, abs=0.05)
    assert fixed.count == 1 and "LWPOLYLINE #2A on layer 'CUT'" in fixed.notes[0]


def _rect(x, y, w, hh):
    return [(x, y), (x + w, y), (x + w, y + hh), (x, y + hh)]


def test_holes_inside_holes_in_any_entity_order(tmp_path, h, table):
    """Two parts, each a plate with a hole holding an island with a hole (depth 3), entities shuffled;
    the second part's island (a diamond) touches its hole's edge. No KeyError; roles by depth; holes
    cut before the outline around them."""
    loops = []
    for x0 in (0.0, 200.0):
        loops += [_rect(x0, 0, 150, 150), _rect(x0 + 10, 10, 130, 130), _rect(x0 + 40, 60, 30, 30)]
    loops += [_rect(30, 30, 90, 90), [(210, 75), (255, 30), (300, 75), (255, 120)]]
    random.Random(14).shuffle(loops)

    def build(doc):
        for loop in loops:
            doc.modelspace().add_lwpolyline(loop, close=True)
    res = plan_job(str(h.make_dxf(tmp_path / "nested.dxf", build)), table,
                   CamOptions(place="lower-left", lead="none", kerf=0.2, tol=Tolerances()))
    assert (res.stats["parts"], res.stats["holes"]) == (4, 4)
    seen_outer: set[int] = set()
    for c in res.cuts:  # a hole is never cut after the outline of its own part
        if c.role == "hole":
            assert c.part not in seen_outer
        elif c.role == "outer":
            seen_outer.add(c.part)
