"""G-code checked independently of the code that wrote it: re-read with cellctl.gcode.Interpreter,
traced, and compared with the drawing's own geometry (kerf offsets measured, arcs validated)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from cellctl.cam import CamOptions, plan_job
from cellctl.cam.post import sanitize_comment
from cellctl.errors import EnvelopeError
from cellctl.profile import replace


SQ = np.array([(10, 10), (110, 10), (110, 110), (10, 110)], dtype=float)
SMALL_SQ = np.array([(195, 55), (205, 55), (205, 65), (195, 65)], dtype=float)


def square(msp, x: float, y: float, size: float) -> None:
    msp.add_lwpolyline([(x, y), (x + size, y), (x + size, y + size), (x, y + size)], close=True)


def _two_parts(doc) -> None:
    msp = doc.modelspace()
    square(msp, 10, 10, 100)
    msp.add_circle((60, 60), 10)                 # hole of part 1
    msp.add_circle((200, 60), 20)                # part 2 ...
    square(msp, 195, 55, 10)                     # ... with a square hole


def _classify(run) -> str:
    c = run.points.mean(axis=0)
    r = np.hypot(*(run.points - [60, 60]).T)
    if abs(c[0] - 60) < 5 and r.max() < 15:
        return "hole1"
    if c[0] < 120:
        return "outer1"
    r2 = np.hypot(*(run.points - [200, 60]).T)
    return "hole2" if r2.max() < 9 else "outer2"


@pytest.mark.parametrize("kerf", [0.0, 1.0, 0.25])
def test_cut_path_lies_on_the_offset_geometry(tmp_path, table, kerf, h):
    path = h.make_dxf(tmp_path / "parts.dxf", _two_parts)
    res = plan_job(str(path), table, CamOptions(kerf=kerf, lead="none"))
    runs = h.trace(res.gcode, table)
    assert len(runs) == 4
    r = kerf / 2
    tol = 0.01 + 0.005 + 2e-4  # chord + arc fit + 4-decimal output
    seen = []
    for run in runs:
        kind = _classify(run)
        seen.append(kind)
        assert run.arc_radius_error < 1e-3
        p = run.points
        if kind == "outer1":
            d = h.dist(p, SQ)
            assert np.all(np.abs(d - r) <= tol), (kind, np.abs(d - r).max())
            assert np.all((p[:, 0] <= 10 + 1e-3) | (p[:, 0] >= 110 - 1e-3) | (p[:, 1] <= 10 + 1e-3)
                          | (p[:, 1] >= 110 - 1e-3))  # outside (or on) the square
        elif kind == "hole1":
            assert np.all(np.abs(np.hypot(*(p - [60, 60]).T) - (10 - r)) <= tol)
        elif kind == "outer2":
            assert np.all(np.abs(np.hypot(*(p - [200, 60]).T) - (20 + r)) <= tol)
        else:
            d = h.dist(p, SMALL_SQ)
            assert np.all(np.abs(d - r) <= tol), (kind, np.abs(d - r).max())
            assert np.all((np.abs(p[:, 0] - 200) <= 5 + 1e-3) & (np.abs(p[:, 1] - 60) <= 5 + 1e-3))
        # closed: ends where it started
        assert np.hypot(*(p[0] - p[-1])) < 1e-3
    assert sorted(seen) == ["hole1", "hole2", "outer1", "outer2"]
    assert seen.index("hole1") < seen.index("outer1")
    assert seen.index("hole2") < seen.index("outer2")


def test_circles_come_out_as_arcs_with_exact_radius(tmp_path, table, h):
    path = h.make_dxf(tmp_path / "c.dxf", lambda d: d.modelspace().add_circle((50, 50), 25))
    res = plan_job(str(path), table, CamOptions(lead="none"))
    arcs = [ln for ln in res.gcode.splitlines() if ln.startswith(("G2 ", "G3 "))]
    assert len(arcs) == 2 and not any(ln.startswith("G1 X") for ln in res.gcode.splitlines())
    run, = h.trace(res.gcode, table)
    assert np.abs(np.hypot(*(run.points - 50).T) - 25).max() < 2e-4


def test_leads_sit_in_the_waste(tmp_path, table, h):
    path = h.make_dxf(tmp_path / "parts.dxf", _two_parts)
    for lead in ("arc", "line"):
        res = plan_job(str(path), table, CamOptions(kerf=1.0, lead=lead, lead_length=2.0))
        for cut in res.cuts:
            assert len(cut.lead_in) == 1 and len(cut.lead_out) == 1
            start = cut.lead_in.start[0]
            if cut.role == "outer":
                assert not cut_inside(start, cut)  # outside the outline
            else:
                assert cut_inside(start, cut)      # inside the hole


def cut_inside(pt, cut) -> bool:
    import shapely

    from cellctl.cam.segments import flatten
    return shapely.Polygon(flatten(cut.path, 0.01)).contains(shapely.Point(pt))


def test_vanishing_hole_is_reported_not_dropped(tmp_path, table, h):
    def build(doc):
        msp = doc.modelspace()
        square(msp, 10, 10, 50)
        msp.add_circle((30, 30), 0.3)  # a 0.6 mm hole: gone under a 1 mm kerf
    path = h.make_dxf(tmp_path / "v.dxf", build)
    res = plan_job(str(path), table, CamOptions(kerf=1.0))
    assert len(res.stats["vanished"]) == 1
    assert "vanishes" in res.stats["vanished"][0] and "CIRCLE" in res.stats["vanished"][0]
    assert any("vanishes" in w for w in res.warnings)
    assert len(h.trace(res.gcode, table)) == 1


def test_ellipse_and_spline_within_chord_tolerance(tmp_path, table, h):
    def build(doc):
        msp = doc.modelspace()
        msp.add_ellipse((100, 100), major_axis=(40, 0), ratio=0.5)
    path = h.make_dxf(tmp_path / "e.dxf", build)
    res = plan_job(str(path), table, CamOptions(lead="none"))
    assert any(ln.startswith(("G2", "G3")) for ln in res.gcode.splitlines())  # biarcs, not chords
    run, = h.trace(res.gcode, table)
    t = np.linspace(0, 2 * np.pi, 200001)
    ell = np.stack([100 + 40 * np.cos(t), 100 + 20 * np.sin(t)], axis=1)
    from scipy.spatial import cKDTree
    d, _ = cKDTree(ell).query(run.points)
    assert d.max() <= 0.01 + 1e-3


def test_holes_before_outer_on_a_real_drawing(table, h):
    res = plan_job(str(h.DATA / "ez_forms.dxf"), table, CamOptions(place="lower-left"))
    assert res.stats["parts"] == 23 and res.stats["holes"] == 17
    pos_outer = {c.part: k for k, c in enumerate(res.cuts) if c.role == "outer"}
    for k, c in enumerate(res.cuts):
        if c.role == "hole":
            assert k < pos_outer[c.part]
    assert res.stats["travel_length_mm"] < res.stats["travel_file_order_mm"]


def test_modes_laser_plasma_router(tmp_path, table, h):
    path = h.make_dxf(tmp_path / "sq.dxf", lambda d: square(d.modelspace(), 10, 10, 40))
    laser = plan_job(str(path), replace(table, cutter=replace(table.cutter, spindle=800, pierce_delay=0.2)),
                     CamOptions(mode="laser", lead="none"))
    lines = laser.gcode.splitlines()
    assert "M4 S800" in lines and "M5" in lines and "G4 P0.2" in lines
    assert not any(ln.startswith("G1 Z") for ln in lines)
    runs = h.trace(laser.gcode, table, mode="laser")
    assert len(runs) == 1 and np.abs(h.dist(runs[0].points, np.array(
        [(10, 10), (50, 10), (50, 50), (10, 50)], float))).max() < 1e-3
    plasma = plan_job(str(path), replace(table, cutter=replace(table.cutter, mode="plasma", cut_z=1.5,
                                                               pierce_delay=0.5)), CamOptions(lead="none"))
    pl = plasma.gcode.splitlines()
    i = pl.index("M3")
    assert pl[i - 1] == "G0 Z1.5" and pl[i + 1] == "G4 P0.5" and "M5" in pl[i:]
    router = plan_job(str(path), replace(table, cutter=replace(table.cutter, mode="router", cut_z=-3.0,
                                                               pass_depth=1.2)), CamOptions(lead="none"))
    depths = sorted({round(r.z, 3) for r in h.trace(router.gcode, table)})
    assert depths == [-3.0, -2.4, -1.2]
    assert router.stats["pierces"] == 3


def test_tabs_leave_material(tmp_path, table, h):
    path = h.make_dxf(tmp_path / "sq.dxf", lambda d: square(d.modelspace(), 10, 10, 100))
    res = plan_job(str(path), table, CamOptions(lead="none", tabs=4, tab_width=3.0))
    runs = h.trace(res.gcode, table)
    assert len(runs) == 5  # four gaps split one loop into five runs
    cut = sum(float(np.sum(np.hypot(*np.diff(r.points, axis=0).T))) for r in runs)
    assert abs(cut - (400 - 4 * 3.0)) < 0.05
    router = plan_job(str(path), replace(table, cutter=replace(table.cutter, mode="router", cut_z=-2.0,
                                                               pass_depth=1.0)),
                      CamOptions(lead="none", tabs=2, tab_width=4.0, tab_height=0.5))
    zs = {round(r.z, 3) for r in h.trace(router.gcode, table)}
    assert -1.5 in zs  # the last pass rises to the tab top over each tab


def test_linuxcnc_post_and_sanitised_comments(tmp_path, table, h):
    nasty = tmp_path / "part (v2) $H ?!~ é;%.dxf"
    path = h.make_dxf(nasty, lambda d: square(d.modelspace(), 10, 10, 40))
    res = plan_job(str(path), table, CamOptions(post="linuxcnc"))
    lines = res.gcode.splitlines()
    assert lines[0] == "%" and lines[-1] == "%" and any("G64" in ln for ln in lines)
    for ln in lines:
        if ln.startswith("("):
            assert re.fullmatch(r"\([A-Za-z0-9 _.,:/=+#*-]*\)", ln), ln
        assert not set(ln) & set("?!~$;") and ln.isascii()
    assert sanitize_comment("a(b)c;d%e$f?g!h~i\x18j\x85k") == "(a b c d e f g h i j k)"


def test_outside_the_envelope_refuses_to_build(tmp_path, table, h):
    path = h.make_dxf(tmp_path / "far.dxf", lambda d: square(d.modelspace(), 1190, 10, 40))
    with pytest.raises(EnvelopeError) as ei:
        plan_job(str(path), table, CamOptions())
    msg = str(ei.value)
    assert "far.dxf" in msg and "LWPOLYLINE #" in msg and "X 1230.000 > 1200.000" in msg and "\n" not in msg


def test_layer_operations_and_leads_inside_the_envelope(tmp_path, h):
    from cellctl.profile import load_profile

    def build(doc):  # a flattened pattern as cellctl.flatten writes it: corner at the origin, CUT + MARK
        msp = doc.modelspace()
        msp.add_lwpolyline([(0, 0), (120, 0), (120, 80), (0, 80)], close=True, dxfattribs={"layer": "CUT"})
        msp.add_lwpolyline([(30, 30), (50, 30), (50, 50), (30, 50)], close=True, dxfattribs={"layer": "CUT"})
        msp.add_lwpolyline([(10, 70), (100, 70)], dxfattribs={"layer": "MARK"})
        msp.add_circle((90, 20), 5, dxfattribs={"layer": "DIM"})
    path = h.make_dxf(tmp_path / "pattern.dxf", build)
    prof = load_profile(None)  # the 200 mm default machine, work origin at its corner
    res = plan_job(str(path), prof, CamOptions(layer_ops=(("MARK", "mark"), ("dim", "ignore"))))
    assert res.stats["marks"] == 1 and res.stats["cuts"] == 2 and res.stats["parts"] == 1
    assert all(len(c.lead_in) == 1 for c in res.cuts)  # the outline's lead found room inside the envelope
    runs = h.trace(res.gcode, prof)
    first = runs[0].points
    assert np.allclose(first[[0, -1]], [(10, 70), (100, 70)]) or np.allclose(first[[0, -1]], [(100, 70), (10, 70)])
    allp = np.vstack([r.points for r in runs])
    assert allp.min() >= 0.0 and allp.max() <= 200.0
    assert not any(np.hypot(*(r.points - [90, 20]).T).max() < 6 for r in runs)  # DIM ignored


def test_placement_and_drawing_order(tmp_path, table, h):
    from cellctl.cam.segments import bounds

    def build(doc):
        msp = doc.modelspace()
        for x in (-500, -100, -300):
            msp.add_circle((x, -50), 10)
    path = h.make_dxf(tmp_path / "neg.dxf", build)
    with pytest.raises(EnvelopeError):
        plan_job(str(path), table, CamOptions())
    centred = plan_job(str(path), table, CamOptions(place="center", lead="none"))
    allb = np.array([bounds(c.path) for c in centred.cuts])
    assert (allb[:, 0].min() + allb[:, 2].max()) / 2 == pytest.approx(600, abs=1e-6)
    assert (allb[:, 1].min() + allb[:, 3].max()) / 2 == pytest.approx(600, abs=1e-6)
    plain = plan_job(str(path), table, CamOptions(place="lower-left", lead="none", optimise=False))
    # drawing order kept: circle centres in file order
    centres = [round(float((bounds(c.path)[0] + bounds(c.path)[2]) / 2)) for c in plain.cuts]
    assert centres == [15, 415, 215]
    assert plain.stats["travel_length_mm"] >= plan_job(str(path), table, CamOptions(
        place="lower-left", lead="none")).stats["travel_length_mm"]
