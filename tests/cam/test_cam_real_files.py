"""Every real drawing in tests/data/dxf either converts or fails with a specific one-line error."""

from __future__ import annotations

import ezdxf
import numpy as np
import pytest

from cellctl.cam import CamOptions, load_drawing, plan_job
from cellctl.cam.segments import distance_to_segments
from cellctl.errors import CellError, DxfError, EnvelopeError, GeometryError
from cellctl.profile import Envelope, replace

# file -> (options, expected: ("ok", parts, holes) or (error class, text in the message))
CASES = {
    "ez_1_polylines.dxf": ({"place": "lower-left"}, (EnvelopeError, "leaves the machine envelope")),
    "ez_3_us_main.dxf": ({"place": "lower-left"}, ("ok", 1, 0)),
    "ez_AC1003_LINE_Example.dxf": ({}, (DxfError, "has no units")),
    "ez_Leica_Disto_S910.dxf": ({}, (DxfError, "has no units")),
    "ez_POLI-ALL210_12.DXF": ({"units": "mm", "place": "lower-left"}, ("ok", 12, 0)),
    "ez_bin_dxf_r12.dxf": ({"units": "mm", "place": "lower-left"}, (GeometryError, "no closed contour")),
    "ez_cc_dxflib.dxf": ({"units": "mm", "place": "lower-left"}, ("ok", 1, 0)),
    # a square inscribed in its circle, 4 times: the square touches the circle from inside, a hole
    "ez_custom_blocks.dxf": ({"place": "lower-left"}, ("ok", 4, 4)),
    "ez_duplicate_handles.dxf": ({"units": "mm", "place": "lower-left"}, ("ok", 1, 2)),
    "ez_forms.dxf": ({"place": "lower-left"}, ("ok", 23, 17)),
    "ez_hatches_2.dxf": ({"place": "lower-left"}, (EnvelopeError, "X 1206.168 > 1200.000")),  # inches: too big
    "ez_issue1106.dxf": ({"units": "mm", "place": "lower-left"}, ("ok", 3, 0)),
    "ez_no_layouts.dxf": ({"place": "lower-left"}, ("ok", 1, 1)),
    # the straightest walk through its shared edges crosses itself once: repaired into simple contours
    "ez_recover01.dxf": ({"units": "mm", "place": "lower-left"}, ("ok", 25, 13)),
}


def test_every_shared_file_is_covered(h):
    assert sorted(p.name for p in h.DATA.glob("*") if p.suffix.lower() == ".dxf") == sorted(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_real_file_converts_or_fails_specifically(name, h, table):
    opts, expect = CASES[name]
    path = str(h.DATA / name)
    if expect[0] == "ok":
        res = plan_job(path, table, CamOptions(**opts))
        assert (res.stats["parts"], res.stats["holes"]) == expect[1:]
        runs = h.trace(res.gcode, table)  # the core interpreter accepts every line
        assert runs and max(r.arc_radius_error for r in runs) < 1e-3
        env = table.work_envelope()
        allp = np.vstack([r.points for r in runs])
        assert allp[:, 0].min() >= env.x[0] and allp[:, 0].max() <= env.x[1]
        assert allp[:, 1].min() >= env.y[0] and allp[:, 1].max() <= env.y[1]
    else:
        cls, text = expect
        with pytest.raises(cls) as ei:
            plan_job(path, table, CamOptions(**opts))
        msg = str(ei.value)
        assert text in msg and name in msg and "\n" not in msg


def test_units_are_asked_for_then_honoured(h, table):
    path = str(h.DATA / "ez_AC1003_LINE_Example.dxf")
    with pytest.raises(DxfError, match="pass --units"):
        load_drawing(path)
    res = plan_job(path, table, CamOptions(units="in", place="lower-left"))
    assert res.stats["scale_to_mm"] == pytest.approx(25.4) and res.stats["units_from"] == "--units"
    assert any("ezdxf.recover" in r for r in res.stats["repairs"])  # plain readfile fails on AC1003


def test_metres_drawing_converts_on_a_large_machine(h, table):
    big = replace(table, envelope=Envelope((-1e6, 0), (-1e6, 0), (-100, 0)), work_origin=(-1e6, -1e6, -50))
    res = plan_job(str(h.DATA / "ez_1_polylines.dxf"), big, CamOptions(place="lower-left"))
    # five quadrilaterals drawn over each other: cut as the outline of their union (with 2 holes)
    assert res.stats["units"] == "m" and (res.stats["parts"], res.stats["holes"]) == (4, 2)
    assert any("overlapping contours" in w for w in res.warnings)
    assert res.stats["travel_length_mm"] < res.stats["travel_file_order_mm"]


def test_recovered_file_reports_repairs_and_duplicates(h):
    d = load_drawing(h.DATA / "ez_recover01.dxf", units="mm")
    assert any("missing EOF" in r for r in d.repairs) and any("recover" in r for r in d.repairs)
    from cellctl.cam import Tolerances
    from cellctl.cam.chaining import chain
    _, rep = chain(d.segments, Tolerances())
    # 1441 LINEs, 20 of zero length; the remaining exact duplicates are cut once
    assert len(d.segments) == 1421 and rep.exact_duplicates == 239


def test_open_geometry_can_be_cut_as_drawn(h, table):
    res = plan_job(str(h.DATA / "ez_bin_dxf_r12.dxf"), table, CamOptions(units="mm", place="lower-left",
                                                                         cut_open=True))
    assert res.stats["open_contours"] == 1 and res.stats["cuts"] == 1
    assert any("open contour from" in w for w in res.warnings)


def test_points_only_drawing_pierces_each_point(h, table):
    res = plan_job(str(h.DATA / "ez_Leica_Disto_S910.dxf"), table, CamOptions(units="mm", place="lower-left"))
    assert res.stats["points"] == 11 and res.stats["pierces"] == 11


def test_real_splines_within_tolerance(h):
    path = h.DATA / "ez_no_layouts.dxf"  # cm: 0.01 mm is 0.001 drawing units
    d = load_drawing(path)
    for sp in ezdxf.readfile(path).modelspace().query("SPLINE"):
        bs = sp.construction_tool()
        ts = np.linspace(bs.knots()[0], bs.knots()[-1], 20001)
        truth = np.array([(p.x, p.y) for p in bs.points(ts.tolist())]) * d.scale
        assert distance_to_segments(truth, d.segments).max() <= 0.01 + 1e-6


def test_every_error_is_a_cell_error():
    assert all(issubclass(e[1][0], CellError) for e in CASES.values() if e[1][0] != "ok")
