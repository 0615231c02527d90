"""The array fast path for plain drawings reads exactly what the ezdxf path reads (the ezdxf path is
the oracle: same segments, same order, same entities, notes, ignored types and units), and hands
everything it does not fully understand back to ezdxf."""

from __future__ import annotations

import ezdxf
import numpy as np
import pytest

from cellctl.cam.dxf_fast import read_fast
from cellctl.cam.dxf_import import load_drawing
from cellctl.errors import DxfError


def _same(path, **kw):
    a = load_drawing(path, fast=True, **kw)
    b = load_drawing(path, fast=False, **kw)
    assert len(a.segments) == len(b.segments)
    for k in ("start", "end", "bulge"):
        assert np.allclose(getattr(a.segments, k), getattr(b.segments, k), atol=1e-12)
    assert [a.sources[i].describe() for i in a.segments.src] == [b.sources[i].describe() for i in b.segments.src]
    assert np.allclose(a.points, b.points)
    assert [a.sources[i].describe() for i in a.point_src] == [b.sources[i].describe() for i in b.point_src]
    assert (a.notes, a.layers, dict(a.ignored), a.units, a.units_from, a.scale, a.units_note) == \
        (b.notes, b.layers, dict(b.ignored), b.units, b.units_from, b.scale, b.units_note)
    return a


def _plain(doc):
    msp = doc.modelspace()
    msp.add_line((0, 0), (10, 0), dxfattribs={"layer": "CUT"})
    msp.add_line((3, 3), (3, 3))                                   # zero length: dropped by both
    msp.add_arc((5, 5), 4, 350, 20, dxfattribs={"layer": "CUT"})   # across 0 deg
    msp.add_arc((20, 5), 2, 0, 300)
    msp.add_circle((30, 30), 6)
    msp.add_circle((40, 30), 0)                                    # zero radius: a note
    msp.add_lwpolyline([(0, 50, 0, 0, 0.4), (10, 50, 0, 0, -2.5), (10, 60), (0, 60)], format="xyseb", close=True)
    msp.add_lwpolyline([(50, 50), (60, 55)], dxfattribs={"layer": "MARK"})
    msp.add_lwpolyline([(70, 70)])                                 # one vertex: a note
    msp.add_point((1, 2))
    msp.add_text("label")                                          # ignored, counted
    msp.add_hatch()


def test_plain_drawing_reads_the_same_both_ways(tmp_path, h):
    path = h.make_dxf(tmp_path / "plain.dxf", _plain)
    assert read_fast(path.read_bytes()) is not None                 # it did take the fast path
    d = _same(path)
    assert d.ignored["TEXT"] == 1 and any("zero radius" in n for n in d.notes)
    _same(path, layers=["cut"])
    with pytest.raises(DxfError, match="no layer named 'nope'"):
        load_drawing(path, layers=["nope"])


def test_units_from_the_header_both_ways(tmp_path, h):
    def meas(doc):
        del doc.header["$INSUNITS"]
        doc.header["$MEASUREMENT"] = 0
        doc.modelspace().add_line((0, 0), (1, 1))
    path = h.make_dxf(tmp_path / "m.dxf", meas, units=None)
    assert _same(path).units_note == "units: inches, from $MEASUREMENT = 0; no $INSUNITS"


@pytest.mark.parametrize("kind", ["insert", "spline", "ocs", "r12", "paper", "dup"])
def test_anything_else_goes_to_ezdxf(tmp_path, h, kind):
    def build(doc):
        msp = doc.modelspace()
        msp.add_line((0, 0), (10, 0))
        if kind == "insert":
            doc.blocks.new("B").add_circle((0, 0), 1)
            msp.add_blockref("B", (5, 5))
        elif kind == "spline":
            msp.add_spline([(0, 0), (5, 5), (10, 0), (15, 5)])
        elif kind == "ocs":
            msp.add_arc((5, 5), 2, 0, 90, dxfattribs={"extrusion": (0, 0, -1)})
        elif kind == "paper":
            doc.layouts.get("Layout1").add_line((0, 0), (1, 1))
    path = h.make_dxf(tmp_path / f"{kind}.dxf", build, version="R12" if kind == "r12" else "R2010")
    if kind == "dup":  # two entities with one handle
        text = path.read_text()
        doc = ezdxf.readfile(path)
        hnd = next(iter(doc.modelspace())).dxf.handle
        other = doc.layers.get("0").dxf.handle
        path.write_text(text.replace(f"\n  5\n{other}\n", f"\n  5\n{hnd}\n", 1))
    assert read_fast(path.read_bytes()) is None
    _same(path, units="mm")


def test_damaged_structure_goes_to_ezdxf(tmp_path, h):
    path = h.make_dxf(tmp_path / "d.dxf", lambda doc: doc.modelspace().add_line((0, 0), (1, 0)))
    text = path.read_text()
    path.write_text(text.replace("  0\nSECTION\n  2\nENTITIES", "  0\nLINE\n  0\nSECTION\n  2\nENTITIES", 1))
    assert read_fast(path.read_bytes()) is None


@pytest.mark.parametrize("name", ["ez_1_polylines.dxf", "ez_3_us_main.dxf"])
def test_real_plain_files_read_the_same_both_ways(h, name):
    assert read_fast((h.DATA / name).read_bytes()) is not None
    _same(h.DATA / name, units="mm")
