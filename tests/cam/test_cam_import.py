"""Import of every entity type and every trap, on drawings generated with ezdxf (ground truth analytic)."""

from __future__ import annotations

import math

import ezdxf
import numpy as np
import pytest
import shapely
from ezdxf.math import Vec3

from cellctl.cam import CamOptions, Tolerances, load_drawing, plan_job
from cellctl.cam.chaining import chain
from cellctl.cam.contours import build_contours, nest
from cellctl.cam.segments import bounds, distance_to_segments, flatten, lengths, signed_area
from cellctl.errors import DxfError, GeometryError


def contours_of(path, **kw):
    d = load_drawing(path, **kw)
    ch, rep = chain(d.segments, Tolerances())
    cs = build_contours(ch, d.sources, 0.01, str(path))
    return d, ch, rep, cs, nest(cs)


def test_line_square_and_circle(tmp_path, h):
    def build(doc):
        msp = doc.modelspace()
        for a, b in [((0, 0), (30, 0)), ((30, 0), (30, 30)), ((0, 30), (30, 30)), ((0, 0), (0, 30))]:
            msp.add_line(a, b)  # one drawn backwards: chaining must flip it
        msp.add_circle((15, 15), 5)
    d, ch, _, cs, parts = contours_of(h.make_dxf(tmp_path / "a.dxf", build))
    assert len(cs) == 2 and len(parts) == 1 and len(parts[0].holes) == 1
    areas = sorted(c.area for c in cs)
    assert areas[0] == pytest.approx(math.pi * 25, rel=1e-9) and areas[1] == pytest.approx(900, rel=1e-12)


def test_arc_with_extrusion_minus_z_lands_mirrored_and_reversed(tmp_path, h):
    # OCS (0,0,-1): OCS x maps to WCS -x, and a counter-clockwise OCS arc runs clockwise in WCS
    def build(doc):
        msp = doc.modelspace()
        msp.add_arc((20, 0), 10, 0, 180, dxfattribs={"extrusion": (0, 0, -1)})
        msp.add_line((-30, 0), (-10, 0))
    path = h.make_dxf(tmp_path / "ocs.dxf", build)
    doc = ezdxf.readfile(path)
    arc = [e for e in doc.modelspace() if e.dxftype() == "ARC"][0]
    d, ch, _, cs, _ = contours_of(path)
    assert len(cs) == 1
    c = cs[0]
    assert c.area == pytest.approx(math.pi * 100 / 2, rel=1e-9)
    x0, y0, x1, y1 = bounds(c.seg)
    assert (x0, y0, x1, y1) == pytest.approx((-30, 0, -10, 10), abs=1e-9)
    # the arc's WCS midpoint per ezdxf itself lies on our path
    mid = next(iter(arc.vertices([90.0])))
    assert distance_to_segments(np.array([[mid.x, mid.y]]), c.seg)[0] < 1e-9
    assert mid.y == pytest.approx(10)


def test_lwpolyline_bulges_and_ocs_polyline(tmp_path, h):
    def build(doc):
        msp = doc.modelspace()
        # a slot: 20 x 10 rectangle with half circles at both ends (bulge 1)
        msp.add_lwpolyline([(0, 0, 0, 0, 0), (20, 0, 0, 0, 1), (20, 10, 0, 0, 0), (0, 10, 0, 0, 1)],
                           format="xyseb", close=True)
        # the same slot in an OCS with extrusion (0,0,-1), at OCS x = -100 (WCS x = +100)
        msp.add_lwpolyline([(-100, 0, 0, 0, 0), (-80, 0, 0, 0, 1), (-80, 10, 0, 0, 0), (-100, 10, 0, 0, 1)],
                           format="xyseb", close=True, dxfattribs={"extrusion": (0, 0, -1)})
        msp.add_polyline2d([(0, 50), (20, 50), (20, 60), (0, 60)], format="xy", close=True)
    d, ch, _, cs, parts = contours_of(h.make_dxf(tmp_path / "p.dxf", build))
    slot = 200 + math.pi * 25
    got = sorted((round(bounds(c.seg)[0], 6), round(c.area, 6)) for c in cs)
    assert got == [(-5.0, round(slot, 6)), (0.0, 200.0), (80.0, round(slot, 6))] or \
        got == sorted([(-5.0, round(slot, 6)), (0.0, 200.0), (75.0, round(slot, 6))])
    mirrored = [c for c in cs if bounds(c.seg)[0] > 50][0]
    assert bounds(mirrored.seg) == pytest.approx((75, 0, 105, 10), abs=1e-9)
    assert len(parts) == 3


def _polyline_with_frame(msp, ctrl, fit_pts=None, closed=False):
    pl = msp.add_polyline2d([], dxfattribs={"flags": 4 | (1 if closed else 0), "smooth_type": 6})
    for p in ctrl:
        pl.append_vertex(p, dxfattribs={"flags": 16})
    for p in fit_pts or []:
        pl.append_vertex(p, dxfattribs={"flags": 8})
    return pl


def test_spline_fit_and_curve_fit_polylines(tmp_path, h):
    ctrl = [(0, 0), (10, 20), (30, 20), (40, 0)]

    def build(doc):
        msp = doc.modelspace()
        _polyline_with_frame(msp, ctrl)  # control frame only: the curve is the cubic B-spline
        fit = [(0, 100), (10, 110), (20, 100)]
        _polyline_with_frame(msp, [(0, 100), (10, 120), (20, 100)], fit_pts=fit)  # fit vertices win
        cf = msp.add_polyline2d([(0, 200, 0, 0, 0.5), (20, 200, 0, 0, 0)], format="xyseb",
                                dxfattribs={"flags": 2})
        del cf
    d = load_drawing(h.make_dxf(tmp_path / "sf.dxf", build))
    bs = ezdxf.math.BSpline([Vec3(p) for p in ctrl], order=4)
    truth = np.array([(p.x, p.y) for p in bs.approximate(2000)])
    first = d.segments.take(np.nonzero(d.segments.src == 0)[0])
    assert distance_to_segments(truth, first).max() < 0.01 + 1e-6
    second = d.segments.take(np.nonzero(d.segments.src == 1)[0])
    assert len(second) == 2 and np.allclose(second.start, [(0, 100), (10, 110)])
    third = d.segments.take(np.nonzero(d.segments.src == 2)[0])
    assert len(third) == 1 and third.bulge[0] == pytest.approx(0.5)


@pytest.mark.parametrize("degree,rational,kink", [(2, False, False), (3, False, False), (5, False, False),
                                                   (2, True, False), (3, False, True)])
def test_splines_fit_within_chord_tolerance(tmp_path, h, degree, rational, kink):
    rng = np.random.default_rng(degree)
    ctrl = [(x, float(rng.uniform(0, 40))) for x in np.linspace(0, 120, 9)]
    order = degree + 1
    n = len(ctrl)
    inner = list(np.linspace(0, 1, n - order + 2)[1:-1])
    if kink:  # an interior knot repeated `degree` times: a corner the fit must keep
        inner = [0.3, 0.5, 0.5, 0.5, 0.8][: n - order]
    knots = [0.0] * order + sorted(inner) + [1.0] * order
    weights = list(rng.uniform(0.5, 2.0, n)) if rational else None

    def build(doc):
        sp = doc.modelspace().add_open_spline(ctrl, degree=degree, knots=knots)
        if weights:
            sp.weights = weights
    path = h.make_dxf(tmp_path / "s.dxf", build)
    d = load_drawing(path)
    bs = ezdxf.math.BSpline([Vec3(p) for p in ctrl], order=order, knots=knots, weights=weights)
    ts = np.linspace(0, 1, 20001)
    truth = np.array([(p.x, p.y) for p in bs.points(ts.tolist())])
    assert distance_to_segments(truth, d.segments).max() <= 0.01 + 1e-6
    # and the other way round: the fitted arcs stay on the curve
    from scipy.spatial import cKDTree
    dist, _ = cKDTree(truth).query(flatten(d.segments, 0.0005))
    assert dist.max() <= 0.01 + 0.01  # + sampling spacing of the truth (~0.006 mm)
    assert (d.segments.bulge != 0).mean() > 0.5  # mostly arcs, not chords
    assert np.allclose(d.segments.start[1:], d.segments.end[:-1], atol=1e-9)


def test_ellipses_full_arc_and_flipped(tmp_path, h):
    def build(doc):
        msp = doc.modelspace()
        msp.add_ellipse((0, 0), major_axis=(30, 0), ratio=0.5)
        msp.add_ellipse((100, 0), major_axis=(30, 0), ratio=0.5, start_param=0, end_param=math.pi)
        msp.add_line((70, 0), (130, 0))
        msp.add_ellipse((200, 0), major_axis=(30, 0), ratio=0.5, start_param=0, end_param=math.pi,
                        dxfattribs={"extrusion": (0, 0, -1)})
        msp.add_line((170, 0), (230, 0))
    d, ch, _, cs, parts = contours_of(h.make_dxf(tmp_path / "e.dxf", build))
    assert len(cs) == 3
    by_x = sorted(cs, key=lambda c: bounds(c.seg)[0])
    full = math.pi * 30 * 15
    band = 0.01 * 2 * math.pi * 23  # chord tolerance times (about) the perimeter, mm^2
    assert by_x[0].area == pytest.approx(full, abs=band)
    assert by_x[1].area == pytest.approx(full / 2, abs=band)
    assert by_x[2].area == pytest.approx(full / 2, abs=band)
    assert bounds(by_x[1].seg)[1] == pytest.approx(0, abs=1e-9) and bounds(by_x[1].seg)[3] > 14.99
    assert bounds(by_x[2].seg)[3] == pytest.approx(0, abs=1e-9) and bounds(by_x[2].seg)[1] < -14.99  # flipped


def test_inserts_nested_scaled_rotated_mirrored(tmp_path, h):
    def build(doc):
        inner = doc.blocks.new("INNER")
        inner.add_lwpolyline([(0, 0), (10, 0), (10, 5), (0, 5)], close=True)
        inner.add_arc((20, 0), 5, 0, 90)              # a quarter arc, closed by two lines
        inner.add_line((20, 0), (25, 0))
        inner.add_line((20, 0), (20, 5))
        outer = doc.blocks.new("OUTER")
        outer.add_blockref("INNER", (0, 0), dxfattribs={"xscale": 2, "yscale": 2})
        msp = doc.modelspace()
        msp.add_blockref("OUTER", (100, 100))                                        # nested, scale 2
        msp.add_blockref("INNER", (300, 100), dxfattribs={"rotation": 90})          # rotated
        msp.add_blockref("INNER", (500, 100), dxfattribs={"xscale": -1})            # mirrored
        msp.add_blockref("INNER", (700, 100), dxfattribs={"xscale": 3, "yscale": 1})  # non-uniform
    d, ch, _, cs, parts = contours_of(h.make_dxf(tmp_path / "ins.dxf", build))
    assert len(cs) == 8 and len(parts) == 8
    got = sorted((round(bounds(c.seg)[0], 6), round(bounds(c.seg)[1], 6), round(c.area, 4)) for c in cs)
    q = math.pi * 25 / 4
    expect = sorted([
        (100, 100, 200), (140, 100, round(4 * q, 4)),          # nested x2
        (295, 100, 50), (295, 120, round(q, 4)),                # rotated 90: (x, y) -> (-y, x)
        (490, 100, 50), (475, 100, round(q, 4)),                # mirrored in x
        (700, 100, 150), (760, 100, round(3 * q, 4)),           # 3 x 1: the arc becomes an elliptic arc
    ])
    assert got == [pytest.approx(e, abs=0.02) for e in expect]  # the elliptic arc: biarcs within 0.01 mm
    assert all(s.dxftype.startswith("INSERT/") for s in d.sources)


def test_minsert_points_and_layers(tmp_path, h, table):
    def build(doc):
        blk = doc.blocks.new("SQ")
        blk.add_lwpolyline([(0, 0), (10, 0), (10, 10), (0, 10)], close=True)
        msp = doc.modelspace()
        msp.add_blockref("SQ", (10, 10)).grid(size=(2, 3), spacing=(20, 20))
        msp.add_point((5, 5))
        msp.add_point((200, 5))
        msp.add_circle((300, 300), 10, dxfattribs={"layer": "ENGRAVE"})
    path = h.make_dxf(tmp_path / "m.dxf", build)
    d, ch, _, cs, parts = contours_of(path)
    assert len(parts) == 7 and len(d.points) == 2
    d2, *_ = contours_of(path, layers=["engrave"])
    assert len(d2.segments) == 2 and len(d2.points) == 0
    with pytest.raises(DxfError, match="no layer named 'nope'"):
        load_drawing(path, layers=["nope"])
    res = plan_job(str(path), table, CamOptions())
    lines = res.gcode.splitlines()
    i = lines.index("G0 X5 Y5")
    assert lines[i + 1].startswith("G1 Z-1") and res.stats["points"] == 2


def _assert_cut_once(runs, drawing: list[np.ndarray], union_length: float) -> None:
    """From the traced G-code alone: the cut covers the drawing (every point of ``drawing``, polylines
    sampled in work mm, lies within 0.005 mm of a cut) and its total length is the union's
    ``union_length`` (mm) — so no stretch is cut twice (a second pass would add its length)."""
    cut = shapely.MultiLineString([r.points for r in runs])
    pts = np.vstack([np.asarray(d, float) for d in drawing])
    gap = shapely.distance(cut, shapely.points(pts))
    assert gap.max() < 0.005, f"not cut: {pts[np.argmax(gap)]} ({gap.max():.4f} mm away)"
    traced = sum(float(np.linalg.norm(np.diff(r.points, axis=0), axis=1).sum()) for r in runs)
    assert traced == pytest.approx(union_length, abs=0.01), "a stretch is cut twice" if traced > union_length else ""


def _line(a, b, n: int = 200) -> np.ndarray:
    return np.asarray(a, float) + (np.asarray(b, float) - np.asarray(a, float)) * np.linspace(0, 1, n)[:, None]


def _arc(c, r: float, a0: float, a1: float, n: int = 400) -> np.ndarray:
    t = np.radians(np.linspace(a0, a1, n))
    return np.column_stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)])


def test_duplicates_and_overlaps_are_cut_once(tmp_path, h, table):
    def build(doc):
        msp = doc.modelspace()
        sq = [((0, 0), (50, 0)), ((50, 0), (50, 50)), ((50, 50), (0, 50)), ((0, 50), (0, 0))]
        for a, b in sq:
            msp.add_line(a, b)
        for a, b in sq:
            msp.add_line(b, a)            # every edge again, reversed
        msp.add_line((10, 0), (30, 0))    # an overlapping piece of the bottom edge
        msp.add_arc((100, 0), 10, 0, 180)
        msp.add_arc((100, 0), 10, 0, 180)  # an exact duplicate arc
        msp.add_line((90, 0), (110, 0))
    res = plan_job(str(h.make_dxf(tmp_path / "dup.dxf", build)), table, CamOptions(lead="none"))
    assert res.stats["duplicates_removed"] == 6  # 4 edges + the arc's two halves (arcs are split at 180 deg)
    assert res.stats["overlap_groups"] == 1 and res.stats["overlap_length_mm"] == pytest.approx(20)
    assert res.stats["cut_length_mm"] == pytest.approx(200 + 20 + math.pi * 10, rel=1e-9)
    runs = h.trace(res.gcode, table)
    assert len(runs) == 2
    # the drawing's union: the square, the half circle and its diameter
    square = [_line(a, b) for a, b in [((0, 0), (50, 0)), ((50, 0), (50, 50)), ((50, 50), (0, 50)), ((0, 50), (0, 0))]]
    _assert_cut_once(runs, square + [_arc((100, 0), 10, 0, 180), _line((90, 0), (110, 0))], 200 + 20 + math.pi * 10)


def test_one_vertex_closed_polyline_is_skipped_with_a_note(tmp_path, h):
    def build(doc):
        msp = doc.modelspace()
        msp.add_lwpolyline([(5, 5)], close=True)
        msp.add_circle((20, 20), 5)
    d = load_drawing(h.make_dxf(tmp_path / "one.dxf", build))
    assert len(d.segments) == 2 and any("1 vertex" in n for n in d.notes)


def test_spline_inside_an_r12_file(tmp_path, table):
    import io

    from ezdxf.lldxf.tagwriter import TagWriter
    doc = ezdxf.new("R2000")
    sp = doc.modelspace().add_spline([(0, 0), (10, 10), (20, 10), (30, 0)])
    buf = io.StringIO()
    sp.export_dxf(TagWriter(buf, dxfversion="AC1015"))
    text = ("0\nSECTION\n2\nHEADER\n9\n$ACADVER\n1\nAC1009\n9\n$INSUNITS\n70\n4\n0\nENDSEC\n"
            "0\nSECTION\n2\nENTITIES\n" + buf.getvalue() + "0\nLINE\n8\n0\n10\n0\n20\n0\n11\n30\n21\n0\n"
            "0\nENDSEC\n0\nEOF\n")
    path = tmp_path / "r12spline.dxf"
    path.write_text(text)
    d = load_drawing(path)
    assert d.dxfversion == "AC1009"
    assert {d.sources[i].dxftype for i in d.segments.src} == {"SPLINE", "LINE"}
    res = plan_job(str(path), table, CamOptions(lead="none"))
    assert res.stats["parts"] == 1


def test_units_from_header_measurement_and_override(tmp_path, h):
    def build(doc):
        doc.modelspace().add_circle((1, 1), 1)
    inch = load_drawing(h.make_dxf(tmp_path / "in.dxf", build, units=1))
    assert inch.units == "in" and inch.units_from == "$INSUNITS"
    assert float(lengths(inch.segments).sum()) == pytest.approx(2 * math.pi * 25.4, rel=1e-9)

    def metric(doc):
        build(doc)
        doc.header["$INSUNITS"] = 0
        doc.header["$MEASUREMENT"] = 1
    m = load_drawing(h.make_dxf(tmp_path / "meas.dxf", metric, units=None))
    assert m.units == "mm" and m.units_from == "$MEASUREMENT"
    cm = load_drawing(tmp_path / "in.dxf", units="cm")
    assert cm.units_from == "--units" and cm.scale == pytest.approx(10)
    with pytest.raises(DxfError, match="unknown unit 'parsec'"):
        load_drawing(tmp_path / "in.dxf", units="parsec")


def test_binary_dxf_reads_like_text(tmp_path):
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    doc.modelspace().add_circle((10, 10), 4)
    doc.modelspace().add_lwpolyline([(0, 0), (30, 0), (30, 30), (0, 30)], close=True)
    doc.saveas(tmp_path / "t.dxf")
    doc.saveas(tmp_path / "b.dxf", fmt="bin")
    assert (tmp_path / "b.dxf").read_bytes().startswith(b"AutoCAD Binary DXF")
    a, b = load_drawing(tmp_path / "t.dxf"), load_drawing(tmp_path / "b.dxf")
    assert np.allclose(a.segments.start, b.segments.start) and np.allclose(a.segments.bulge, b.segments.bulge)


def test_self_intersecting_contour_names_the_entity(tmp_path, h):
    def build(doc):
        doc.modelspace().add_lwpolyline([(0, 0), (10, 10), (10, 0), (0, 10)], close=True,
                                        dxfattribs={"layer": "CUT"})
    path = h.make_dxf(tmp_path / "bow.dxf", build)
    d = load_drawing(path)
    ch, _ = chain(d.segments, Tolerances())
    with pytest.raises(GeometryError) as ei:
        build_contours(ch, d.sources, 0.01, str(path))
    msg = str(ei.value)
    assert "self-intersecting" in msg and "(5.000, 5.000)" in msg and "LWPOLYLINE #" in msg and "'CUT'" in msg


def test_signed_area_and_flatten_agree():
    from cellctl.cam.segments import circle
    c = circle((3, 4), 7, 0)
    assert signed_area(c) == pytest.approx(math.pi * 49)
    assert signed_area(c.reversed()) == pytest.approx(-math.pi * 49)
    pts = flatten(c, 0.001)
    assert np.abs(np.hypot(*(pts - [3, 4]).T) - 7).max() < 1e-9


def test_overlapping_arcs_are_cut_once(tmp_path, h, table):
    def build(doc):
        msp = doc.modelspace()
        msp.add_circle((50, 50), 20)
        msp.add_arc((50, 50), 20, 0, 90)     # lies on the circle: cut it once
        msp.add_arc((50, 50), 20, 300, 30)   # across 0 deg, overlapping both
    res = plan_job(str(h.make_dxf(tmp_path / "arcs.dxf", build)), table, CamOptions(lead="none"))
    assert res.stats["parts"] == 1 and res.stats["cuts"] == 1 and res.stats["open_contours"] == 0
    assert res.stats["cut_length_mm"] == pytest.approx(2 * math.pi * 20, rel=1e-9)
    assert res.stats["overlap_length_mm"] == pytest.approx(20 * math.radians(90 + 90), rel=1e-6)
    _assert_cut_once(h.trace(res.gcode, table), [_arc((50, 50), 20, 0, 360)], 2 * math.pi * 20)


def test_block_splines_fitted_once_and_placed_per_insert(tmp_path, h, monkeypatch):
    """A block of splines inserted rotated, scaled, mirrored and non-uniformly scaled: the cached fit
    placed per INSERT stays within the chord tolerance of ezdxf's own transformed copies."""
    import cellctl.cam.dxf_import as di

    def build(doc):
        blk = doc.blocks.new("ART", base_point=(2, 1))
        blk.add_open_spline([(0, 0), (10, 15), (20, -5), (30, 10), (0, 0)], degree=3)
        blk.add_spline([(0, 20), (8, 28), (16, 20), (24, 30)], dxfattribs={"layer": "MARK"})
        msp = doc.modelspace()
        for k, (sx, sy, rot) in enumerate([(1, 1, 0), (2, 2, 30), (-1, 1, 75), (0.5, 0.5, 200), (2, 1, 10)]):
            msp.add_blockref("ART", (100 * k, 50), dxfattribs={"xscale": sx, "yscale": sy, "rotation": rot,
                                                                "layer": "CUT"})
    path = h.make_dxf(tmp_path / "art.dxf", build)
    d = load_drawing(path)
    assert len(d.sources) == 10 and {s.dxftype for s in d.sources} == {"INSERT/SPLINE"}
    assert sorted({s.layer for s in d.sources}) == ["CUT", "MARK"]
    truth = []
    for ins in ezdxf.readfile(path).modelspace().query("INSERT"):
        for sp in ins.virtual_entities():
            bs = sp.construction_tool()
            ts = np.linspace(bs.knots()[0], bs.knots()[-1], 4001)
            truth.append(np.array([(p.x, p.y) for p in bs.points(ts.tolist())]))
    assert distance_to_segments(np.vstack(truth), d.segments).max() <= 0.01 + 1e-6
    monkeypatch.setattr(di, "BLOCK_SPLINE_CACHE", False)
    ref = load_drawing(path)
    assert [s.describe() for s in ref.sources] == [s.describe() for s in d.sources]
    assert abs(len(ref.segments) - len(d.segments)) <= 0.2 * len(ref.segments)
