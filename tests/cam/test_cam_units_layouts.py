"""Units said plainly (where they came from, a hint when mm would fit, a shop default in the profile),
paper-space layouts (used when model space is empty, --layout, paper units and viewport scale), and a
quiet console (ezdxf's own warnings only in the log file and with -v)."""

from __future__ import annotations

import json
from pathlib import Path

import ezdxf
import pytest

from cellctl.cam import CamOptions, plan_job
from cellctl.cli import main
from cellctl.errors import DxfError, EnvelopeError
from cellctl.profile import load_profile, replace

TABLE = str(Path(__file__).parent / "profiles" / "table_1300x900.toml")


@pytest.fixture
def t1300(h):
    return load_profile(h.TABLE.parent / "table_1300x900.toml")


def _qcad_like(path, w=65.0, hgt=40.0):
    """What QCAD and LibreCAD write by default: $MEASUREMENT = 0 (imperial), no $INSUNITS."""
    doc = ezdxf.new("R2010")
    del doc.header["$INSUNITS"]
    doc.header["$MEASUREMENT"] = 0
    doc.modelspace().add_lwpolyline([(0, 0), (w, 0), (w, hgt), (0, hgt)], close=True)
    doc.saveas(path)
    return str(path)


def test_imperial_by_default_is_explained_and_mm_suggested(tmp_path, t1300):
    path = _qcad_like(tmp_path / "part.dxf")
    with pytest.raises(EnvelopeError) as ei:
        plan_job(path, t1300, CamOptions(place="lower-left", lead="none"))
    msg = str(ei.value)
    assert "leaves the machine envelope" in msg and "\n" not in msg
    assert "units: inches, from $MEASUREMENT = 0; no $INSUNITS" in msg
    assert "the drawing is 1651.0 x 1016.0 mm" in msg            # 65 in x 40 in
    assert "read in mm it would be 65.0 x 40.0 mm and fit the 1300 x 900 mm table" in msg
    assert "pass --units mm" in msg
    res = plan_job(path, t1300, CamOptions(place="lower-left", lead="none", units="mm"))
    assert res.stats["cut_length_mm"] == pytest.approx(2 * (65 + 40))
    assert res.stats["units_note"].startswith("units: mm, from --units (the drawing says no $INSUNITS")


def test_no_hint_when_mm_would_not_fit_either(tmp_path, t1300):
    path = _qcad_like(tmp_path / "big.dxf", w=1400.0)
    with pytest.raises(EnvelopeError) as ei:
        plan_job(path, t1300, CamOptions(place="lower-left"))
    assert "units: inches" in str(ei.value) and "--units mm" not in str(ei.value)


def test_profile_default_unit_for_unitless_drawings(tmp_path, t1300):
    shop = replace(t1300, default_units="mm")
    res = plan_job(_qcad_like(tmp_path / "part.dxf"), shop, CamOptions(place="lower-left", lead="none"))
    assert res.stats["units"] == "mm" and res.stats["units_from"] == "profile"
    assert "work.default_units" in res.stats["units_note"]
    assert res.stats["cut_length_mm"] == pytest.approx(2 * (65 + 40))
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 1                                   # a drawing that says inches stays inches
    doc.modelspace().add_circle((5, 5), 1)
    doc.saveas(tmp_path / "inch.dxf")
    res = plan_job(str(tmp_path / "inch.dxf"), shop, CamOptions(place="lower-left", lead="none"))
    assert res.stats["units_from"] == "$INSUNITS" and res.stats["scale_to_mm"] == pytest.approx(25.4)
    with pytest.raises(DxfError, match="unknown unit 'parsec'"):
        plan_job(_qcad_like(tmp_path / "p2.dxf"), replace(t1300, default_units="parsec"), CamOptions())


def test_profile_file_reads_default_units(tmp_path, h):
    text = (h.TABLE.parent / "table_1300x900.toml").read_text().replace("safe_z = 5.0", 'safe_z = 5.0\ndefault_units = "mm"')
    (tmp_path / "shop.toml").write_text(text)
    assert load_profile(tmp_path / "shop.toml").default_units == "mm"


def test_summary_line_says_where_the_unit_came_from(tmp_path, capsys, h):
    path = _qcad_like(tmp_path / "small.dxf", w=6.5, hgt=4.0)
    code = main(["cam", path, "-o", str(tmp_path / "s.nc"), "--machine", TABLE, "--place", "lower-left",
                 "--no-estimate"])
    out = capsys.readouterr().out
    assert code == 0 and "units: inches, from $MEASUREMENT = 0; no $INSUNITS" in out


def _paper(path, build_layout, model=None):
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    if model:
        model(doc.modelspace())
    lay = doc.layouts.new("Sheet")
    lay.page_setup(size=(420, 297), margins=(0, 0, 0, 0), units="mm")
    build_layout(doc, lay)
    doc.saveas(path)
    return str(path)


def _rect(space, x, y, w, hgt):
    space.add_lwpolyline([(x, y), (x + w, y), (x + w, y + hgt), (x, y + hgt)], close=True)


def test_empty_model_space_cuts_the_layout_and_says_so(tmp_path, table):
    path = _paper(tmp_path / "paper.dxf", lambda doc, lay: _rect(lay, 10, 10, 50, 30))
    res = plan_job(path, table, CamOptions(place="lower-left", lead="none"))
    assert res.stats["space"] == "layout 'Sheet'" and res.stats["cut_length_mm"] == pytest.approx(160)
    assert any("model space is empty: cut layout 'Sheet'" in w for w in res.warnings)
    assert res.stats["units_note"] == "units: mm, from the paper units of layout 'Sheet'"


def test_layout_paper_inches_and_viewport_scale(tmp_path, table):
    def inches(doc, lay):
        lay.page_setup(size=(17, 11), margins=(0, 0, 0, 0), units="inch")
        _rect(lay, 1, 1, 2, 1)
    res = plan_job(_paper(tmp_path / "in.dxf", inches), table, CamOptions(place="lower-left", lead="none"))
    assert res.stats["cut_length_mm"] == pytest.approx(6 * 25.4)

    def scaled(doc, lay):
        lay.add_viewport(center=(200, 150), size=(100, 100), view_center_point=(0, 0), view_height=1000)
        _rect(lay, 10, 10, 5, 3)                     # a 1:10 sheet: 5 x 3 paper mm are 50 x 30 mm
    res = plan_job(_paper(tmp_path / "vp.dxf", scaled), table, CamOptions(place="lower-left", lead="none"))
    assert res.stats["cut_length_mm"] == pytest.approx(160)
    assert "viewport scale 1:10" in res.stats["units_note"]


def test_layout_option_chooses_and_unknown_layout_is_one_line(tmp_path, table, capsys):
    path = _paper(tmp_path / "two.dxf", lambda doc, lay: _rect(lay, 0, 0, 10, 10),
                  model=lambda msp: _rect(msp, 0, 0, 40, 40))
    assert plan_job(path, table, CamOptions(lead="none", place="lower-left")).stats["cut_length_mm"] == pytest.approx(160)
    res = plan_job(path, table, CamOptions(lead="none", place="lower-left", layout="sheet"))
    assert res.stats["cut_length_mm"] == pytest.approx(40) and res.stats["space"] == "layout 'Sheet'"
    code = main(["cam", path, "-o", str(tmp_path / "x.nc"), "--layout", "Plan"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1 and "no layout named 'Plan' (layouts: Model, Layout1, Sheet)" in err[0]


def test_ezdxf_warnings_stay_off_the_console(tmp_path, capsys, h):
    """ez_duplicate_handles.dxf makes ezdxf log 28 'non-unique entity handle' warnings."""
    argv = ["cam", str(h.DATA / "ez_duplicate_handles.dxf"), "-o", str(tmp_path / "d.nc"), "--machine", TABLE,
            "--units", "mm", "--place", "lower-left", "--no-estimate", "--report", str(tmp_path / "r.json")]
    assert main(["--log-file", str(tmp_path / "log.txt"), *argv]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert not [ln for ln in err if "non-unique" in ln or "ezdxf:" in ln]
    assert len(err) == 2 and "repaired: 28 duplicate handle(s) given new handles by ezdxf" in err[0]
    assert (tmp_path / "log.txt").read_text().count("Found non-unique entity handle") == 28
    assert "28 duplicate handle(s) given new handles by ezdxf" in json.loads((tmp_path / "r.json").read_text())["repairs"]
    assert main(["-v", *argv]) == 0
    assert capsys.readouterr().err.count("Found non-unique entity handle") == 28
