"""The cut path equals the drawing's outline offset by half the kerf, both ways (issue 10: within 0.01 mm).

The G-code is traced by the core interpreter (arcs sampled at 0.5 um chords) and compared with an offset
computed here, independently of the CAM code: the drawing's entities sampled on their true circles
(< 0.1 um chords) and grown / shrunk by GEOS with 256 segments per quarter circle (chord error < 1 nm at these
radii). Measured at the default CAM tolerance, every cutter mode, outer contours and holes.
"""

from __future__ import annotations

import math

import ezdxf
import numpy as np
import pytest
import shapely
from ezdxf.math import bulge_to_arc

from cellctl.cam import CamOptions, plan_job
from cellctl.gcode import Interpreter, clean_line
from cellctl.profile import replace

KERF = 0.4
GOAL = 0.01       # issue 10
EXACT = 0.002     # what the exact offset gives: output rounding (0.05 um) and the tracer's samples

RECT = [(10, 10), (70, 10), (70, 50), (10, 50)]
L_HOLE = [(20, 20), (45, 20), (45, 28), (30, 28), (30, 40), (20, 40)]       # reflex corner at (30, 28)
TRIANGLE = [(90, 10), (150, 10), (96, 30)]                                   # an 20 deg corner at (150, 10)
NOTCHED = [(10, 70, 0), (70, 70, 0), (70, 110, 0), (50, 110, -1.0), (30, 110, 0), (10, 110, 0)]  # bitten out
SLOT = [(95, 80, 0), (135, 80, 1.0), (135, 100, 0), (95, 100, 1.0)]          # an obround: lines and half arcs


def _star(cx: float, cy: float, r1: float, r2: float, n: int = 5) -> list[tuple[float, float]]:
    return [(cx + (r1 if k % 2 == 0 else r2) * math.cos(math.pi / 2 + k * math.pi / n),
             cy + (r1 if k % 2 == 0 else r2) * math.sin(math.pi / 2 + k * math.pi / n)) for k in range(2 * n)]


def _development() -> list[tuple[float, float]]:
    """A flattened-pattern-like outline: curved edges as a polyline every 10 mm (turns of 1-2 deg), sharp
    corners (the cut path of such a polyline was 0.014 mm off the offset before the exact offset)."""
    x = np.arange(20.0, 220.001, 10.0)
    top = np.column_stack([x, 240 + 12 * np.sin((x - 20) / 200 * np.pi)])
    bottom = np.column_stack([x[::-1], 170 - 8 * np.sin((x[::-1] - 20) / 200 * np.pi)])
    return np.vstack([top, bottom]).round(3).tolist()


def _drawing(doc) -> None:
    msp = doc.modelspace()
    msp.add_lwpolyline(RECT, close=True)
    msp.add_lwpolyline(L_HOLE, close=True)
    msp.add_lwpolyline(TRIANGLE, close=True)
    msp.add_lwpolyline(NOTCHED, format="xyb", close=True)
    msp.add_lwpolyline(SLOT, format="xyb", close=True)
    msp.add_lwpolyline(_star(200, 40, 30, 12), close=True)
    msp.add_circle((200, 120), 25)
    msp.add_circle((192, 120), 8)                                            # a round hole ...
    msp.add_lwpolyline([(205, 110), (215, 110), (215, 130), (205, 130)], close=True)  # ... and a square one
    msp.add_lwpolyline(_development(), close=True)


def _outline(e) -> np.ndarray:
    """Points of a closed LWPOLYLINE or CIRCLE, arcs sampled on the true circle every 0.5 mrad (chord
    error < 0.1 um at these radii), arc centres from ezdxf.math.bulge_to_arc."""
    if e.dxftype() == "CIRCLE":
        a = np.arange(0.0, 2 * np.pi, 5e-4)
        return np.column_stack([e.dxf.center.x + e.dxf.radius * np.cos(a), e.dxf.center.y + e.dxf.radius * np.sin(a)])
    v = list(e.get_points("xyb"))
    pts = []
    for (x0, y0, b), (x1, y1, _) in zip(v, v[1:] + v[:1]):
        pts.append((x0, y0))
        if b:
            c, _, _, r = bulge_to_arc((x0, y0), (x1, y1), b)
            a0, a1 = math.atan2(y0 - c.y, x0 - c.x), math.atan2(y1 - c.y, x1 - c.x)
            sweep = 4 * math.atan(b)
            a = a0 + np.linspace(0, sweep, int(abs(sweep) / 5e-4) + 2)[1:-1]
            pts += list(zip(c.x + r * np.cos(a), c.y + r * np.sin(a)))
    return np.array(pts)


def _reference(path) -> list[tuple[str, shapely.LinearRing]]:
    """(role, exact offset ring) of every contour, from the entities and GEOS, not from cellctl."""
    doc = ezdxf.readfile(str(path))
    polys = [shapely.Polygon(_outline(e)) for e in doc.modelspace()]
    out = []
    for p in polys:
        hole = any(q is not p and q.area > p.area and q.contains(p) for q in polys)
        grown = p.buffer(-KERF / 2 if hole else KERF / 2, quad_segs=256)
        out.append(("hole" if hole else "outer", grown.exterior))
    return out


def _runs(gcode: str, h, table, mode: str) -> list[np.ndarray]:
    return [r.points for r in h.trace(gcode, table, mode=mode)]


def _distance(points: np.ndarray, lines: list[np.ndarray]) -> np.ndarray:
    """Distance (mm) of each point to the nearest of the polylines (an R-tree of their segments)."""
    segs = np.vstack([np.stack([p[:-1], p[1:]], axis=1) for p in lines])
    tree = shapely.STRtree(shapely.linestrings(segs))
    _, dist = tree.query_nearest(shapely.points(points), return_distance=True, all_matches=False)
    return dist


def _two_way(runs: list[np.ndarray], rings: list[tuple[str, shapely.LinearRing]]) -> list[tuple[float, float]]:
    """Per reference ring: (max distance of its traced cut points from it, max distance of it from them)."""
    out = []
    for _, ring in rings:
        coords = np.asarray(ring.coords)
        mine = [p for p in runs if np.median(_distance(p[::20], [coords])) < 0.05]
        assert mine, "a contour was not cut"
        there = float(_distance(np.vstack(mine), [coords]).max())
        back = float(_distance(np.asarray(ring.segmentize(0.02).coords), mine).max())
        out.append((there, back))
    return out


@pytest.fixture(scope="module")
def shapes(tmp_path_factory):
    """The drawing (mm) and its reference offset rings, made once for the module."""
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    _drawing(doc)
    path = tmp_path_factory.mktemp("kerf") / "shapes.dxf"
    doc.saveas(path)
    return path, _reference(path)


@pytest.mark.parametrize("mode", ["knife", "laser", "plasma", "router"])
def test_cut_path_is_the_exact_kerf_offset_both_ways(shapes, table, h, mode):
    path, rings = shapes
    prof = replace(table, cutter=replace(table.cutter, mode=mode, pierce_delay=0.1,
                                         pass_depth=0.5 if mode == "router" else table.cutter.pass_depth))
    res = plan_job(str(path), prof, CamOptions(kerf=KERF, lead="none"))
    assert sorted(r for r, _ in rings).count("hole") == 3
    figures = _two_way(_runs(res.gcode, h, prof, mode), rings)
    worst = max(max(f) for f in figures)
    print(f"{mode}: two-way max {worst:.5f} mm over {len(rings)} contours")
    assert worst <= EXACT <= GOAL, figures


def _arcs(gcode: str, table) -> list[tuple[np.ndarray, float, np.ndarray, np.ndarray]]:
    """(centre, radius, start, end) in work mm of every G2/G3 block, read by the core interpreter."""
    interp = Interpreter(position=table.to_machine((0.0, 0.0, table.safe_z)), wcs={"G54": table.work_origin})
    out = []
    for n, raw in enumerate(gcode.splitlines(), start=1):
        line = clean_line(raw)
        for b in interp.execute(line, n) if line else []:
            if b.kind == "arc":
                w = np.array(b.wco)[:2]
                c = np.array(b.center)[:2] - w
                out.append((c, float(np.hypot(*(np.array(b.start)[:2] - w - c))), np.array(b.start)[:2] - w,
                            np.array(b.end)[:2] - w))
    return out


def test_outside_corners_are_one_arc_about_the_corner_inside_corners_sharp(shapes, table):
    path, _ = shapes
    res = plan_job(str(path), table, CamOptions(kerf=KERF, lead="none"))
    arcs = _arcs(res.gcode, table)
    r = KERF / 2
    # every outside corner of the rectangle, the triangle and the star's tips: an arc of radius r about
    # it (two halves where the cut starts in its middle) turning by the corner's exterior angle
    star = _star(200, 40, 30, 12)
    corners = [(v, _turn(poly, k)) for poly in (RECT, TRIANGLE, star) for k, v in enumerate(poly)
               if poly is not star or k % 2 == 0]
    corners.append(((30, 28), math.pi / 2))                     # the L hole's reflex corner
    for v, want in corners:
        about = [a for a in arcs if np.hypot(*(a[0] - v)) < 1e-3]
        assert 1 <= len(about) <= 2, (v, len(about))
        assert all(abs(a[1] - r) < 2e-4 for a in about)
        turn = sum(abs(math.atan2(_cross2(a[2] - a[0], a[3] - a[0]), np.dot(a[2] - a[0], a[3] - a[0])))
                   for a in about)
        assert abs(turn - want) < 2e-3, (v, turn, want)
    # the hole's own corners and the star's inner corners are sharp: no arc about them, and the path
    # passes through the exact inside-corner point (the corner moved r along both edge normals)
    for v in [(20, 20), (45, 20), (45, 28), (30, 40), (20, 40), *_star(200, 40, 30, 12)[1::2]]:
        assert not [a for a in arcs if np.hypot(*(a[0] - v)) < 1e-3], v
    ends = np.array([ln for ln in _g1_ends(res.gcode)])
    assert np.min(np.hypot(*(ends - (20 + r, 20 + r)).T)) < 2e-4          # the L hole's corner (20, 20)
    # arcs of the drawing stay arcs about their own centres: slot ends r larger, the notch r smaller
    for c, want in [((135, 90), 10 + r), ((95, 90), 10 + r), ((40, 110), 10 - r), ((200, 120), 25 + r),
                    ((192, 120), 8 - r)]:
        about = [a for a in arcs if np.hypot(*(a[0] - c)) < 1e-3 and abs(a[1] - want) < 2e-4]
        assert about, (c, want)


def _cross2(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _turn(poly: list[tuple[float, float]], k: int) -> float:
    """Exterior angle (rad) of a polygon at vertex k."""
    p, v, n = (np.array(poly[(k + i) % len(poly)], dtype=float) for i in (-1, 0, 1))
    a, b = v - p, n - v
    return abs(math.atan2(a[0] * b[1] - a[1] * b[0], float(a @ b)))


def _g1_ends(gcode: str) -> list[tuple[float, float]]:
    out = []
    for raw in gcode.splitlines():
        if raw.startswith("G1 X"):
            words = dict((w[0], float(w[1:])) for w in raw.split()[1:] if w[0] in "XY")
            out.append((words["X"], words["Y"]))
    return out


def test_leads_and_tabs_leave_the_offset_only_where_they_should(shapes, table, h):
    path, rings = shapes
    lead, tabs, width = 2.0, 2, 3.0
    res = plan_job(str(path), table, CamOptions(kerf=KERF, lead="arc", lead_length=lead, tabs=tabs, tab_width=width))
    runs = _runs(res.gcode, h, table, "knife")
    for role, ring in rings:
        coords = np.asarray(ring.coords)
        mine = [p for p in runs if np.median(_distance(p[::20], [coords])) < 0.05]
        pts = np.vstack(mine)
        d = _distance(pts, [coords])
        off = pts[d > EXACT]
        # off the offset only on the lead-in/out: within the lead's reach of the one pierce point
        pierce = mine[0][0]
        entry = pierce if not len(off) else off[np.argmax(np.hypot(*(off - pierce).T))]
        assert np.all(np.hypot(*(off - pierce).T) <= 2 * math.sqrt(2) * lead + 1e-6), (role, entry)
        # the offset uncovered only over the tabs (outer contours): their total width, to a sample step
        dense = np.asarray(ring.segmentize(0.01).coords)
        gaps = _distance(dense, mine)
        edge = np.hypot(*np.diff(dense, axis=0).T)
        uncovered = float(edge[(gaps[:-1] > EXACT) & (gaps[1:] > EXACT)].sum())
        want = tabs * width if role == "outer" else 0.0
        assert abs(uncovered - want) <= 0.05 * tabs + 0.02, (role, uncovered, want)


def _hard(doc) -> None:
    """Contours the exact construction hands to the GEOS buffer: a noisy outline (many segments shorter
    than the offset, turning both ways), a slot narrower than the kerf, a hole that splits in two."""
    msp = doc.modelspace()
    a = np.linspace(0, 2 * np.pi, 3000, endpoint=False)
    r = 20 + 0.05 * np.sin(a * 517) + 0.03 * np.cos(a * 1301)
    msp.add_lwpolyline(np.column_stack([40 + r * np.cos(a), 40 + r * np.sin(a)]).round(4).tolist(), close=True)
    msp.add_lwpolyline([(80, 10), (120, 10), (120, 50), (100.15, 50), (100.15, 30), (99.85, 30), (99.85, 50),
                        (80, 50)], close=True)                                       # a 0.3 mm slot
    msp.add_lwpolyline([(130, 10), (190, 10), (190, 50), (130, 50)], close=True)
    msp.add_lwpolyline([(140, 20), (155, 20), (155, 29.85), (165, 29.85), (165, 20), (180, 20), (180, 40),
                        (165, 40), (165, 30.15), (155, 30.15), (155, 40), (140, 40)], close=True)  # 0.3 mm neck


def test_contours_beyond_the_exact_construction_stay_within_the_goal(tmp_path, table, h):
    path = h.make_dxf(tmp_path / "hard.dxf", _hard)
    res = plan_job(str(path), table, CamOptions(kerf=KERF, lead="none"))
    doc = ezdxf.readfile(str(path))
    polys = [shapely.Polygon(_outline(e)) for e in doc.modelspace()]
    rings = []
    for k, p in enumerate(polys):
        hole = k == 3
        grown = p.buffer(-KERF / 2 if hole else KERF / 2, quad_segs=256)
        rings += [("hole" if hole else "outer", g.exterior) for g in shapely.get_parts(grown)]
    assert len(rings) == 5                       # the neck closes: the hole is cut as two
    assert any("splits into 2 pieces" in w for w in res.warnings)
    figures = _two_way(_runs(res.gcode, h, table, "knife"), rings)
    worst = max(max(f) for f in figures)
    print(f"hard contours: two-way max {worst:.5f} mm")
    assert worst <= GOAL, figures


def test_offset_areas_follow_steiner_and_the_inner_rectangle():
    """Analytic: a convex polygon grown by d has area A + L d + pi d^2 (its corners become arcs that add
    up to one circle); a rectangle shrunk by d is (w - 2d)(h - 2d). Arcs' areas exact (signed_area)."""
    from cellctl.cam.offset import offset_rings
    from cellctl.cam.segments import Segments, signed_area

    tri = np.array(TRIANGLE, dtype=float)
    rect = np.array(RECT, dtype=float)
    d = 0.35
    for poly, dist, want in [(tri, d, None), (rect, d, None), (rect, -d, (60 - 2 * d) * (40 - 2 * d))]:
        seg = Segments(poly, np.roll(poly, -1, axis=0), np.zeros(len(poly)), np.zeros(len(poly), dtype=np.int64))
        out, ring, done = offset_rings(seg, np.zeros(len(poly), dtype=np.int64), 1, np.array([dist]))   # counter-clockwise: + is outward
        assert done[0]
        shape = shapely.Polygon(poly)
        if want is None:
            want = shape.area + shape.length * d + math.pi * d * d
        assert abs(signed_area(out) - want) < 1e-9, (signed_area(out), want)


def test_random_contours_exact_where_accepted():
    """Seeded random star-shaped contours with lines and arcs, grown and shrunk by 0.05-1.5 mm: where the
    exact construction accepts a contour, it is within 1 um (Hausdorff) of GEOS's buffer of the contour
    sampled at 0.1 um chords; where GEOS splits or loses the contour, the construction has declined it."""
    from cellctl.cam.contours import Contour
    from cellctl.cam.kerf import exact_offsets
    from cellctl.cam.segments import Segments, flatten, signed_area

    rng = np.random.default_rng(10)
    contours, refs = [], []
    while len(contours) < 240:
        n = int(rng.integers(3, 30))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        rad = rng.uniform(2.0, 10.0, n)
        pts = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
        bulge = np.where(rng.random(n) < 0.4, rng.uniform(-0.4, 0.4, n), 0.0)
        seg = Segments(pts, np.roll(pts, -1, axis=0), bulge, np.zeros(n, dtype=np.int64))
        fine = shapely.Polygon(flatten(seg, 1e-4))
        if not fine.is_valid or signed_area(seg) <= 0:
            continue
        role = "outer" if len(contours) % 2 == 0 else "hole"
        d = float(rng.choice([0.05, 0.2, 0.5, 1.5]))
        contours.append(Contour(seg, signed_area(seg), shapely.Polygon(flatten(seg, 0.01)), role=role))
        refs.append((fine.buffer(d if role == "outer" else -d, quad_segs=256), d))
    accepted = 0
    for radius in (0.05, 0.2, 0.5, 1.5):
        pick = [k for k, (_, d) in enumerate(refs) if d == radius]
        got = exact_offsets([contours[k] for k in pick], radius, 0.01)
        for k, ex in zip(pick, got):
            ref = refs[k][0]
            if ref.geom_type != "Polygon" or ref.is_empty:
                assert ex is None, (k, ref.geom_type)
                continue
            if ex is None:
                continue
            accepted += 1
            mine = flatten(ex[0], 1e-4)
            theirs = np.asarray(ref.exterior.coords)
            mine_d = np.asarray(shapely.LineString(mine).segmentize(0.02).coords)
            theirs_d = np.asarray(ref.exterior.segmentize(0.02).coords)
            gap = max(_distance(mine_d, [theirs]).max(), _distance(theirs_d, [mine]).max())
            assert gap < 1e-3, (k, radius, contours[k].role, gap)
    assert accepted >= 160, accepted  # the construction, not the buffer, does most contours
