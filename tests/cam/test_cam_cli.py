"""``cellctl cam``: outputs written whole, bad input refused with one line and a non-zero exit."""

from __future__ import annotations

import json

import ezdxf
import pytest
from PIL import Image

from cellctl.cli import main
from cellctl.profile import load_profile


def run(argv, capsys):
    code = main(["cam", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def test_full_run_writes_gcode_preview_png_and_report(tmp_path, capsys, h):
    out = tmp_path / "out"
    code, stdout, err = run([h.DATA / "ez_forms.dxf", "-o", out / "f.nc", "--machine", h.TABLE, "--place",
                             "lower-left", "--kerf", "0.3", "--tabs", "2", "--preview", out / "f.svg",
                             "--report", out / "f.json"], capsys)
    assert code == 0, err
    assert "23 parts, 17 holes" in stdout
    gcode = (out / "f.nc").read_text()
    assert gcode.endswith("M2\n") and "G21" in gcode
    svg = (out / "f.svg").read_text()
    assert svg.startswith("<svg") and 'class="rapid"' in svg and 'class="lead"' in svg and '>40</text>' in svg
    with Image.open(out / "f.png") as img:
        assert img.size[0] > 100
    rep = json.loads((out / "f.json").read_text())
    for key in ("cut_length_mm", "travel_length_mm", "pierces", "estimated_time_s", "bounds_mm"):
        assert key in rep
    assert rep["pierces"] == 40 + 23 * 2  # one per contour plus one after each tab
    # cellctl.motion is part of the project: an estimate is always given, at least the cut at full feed
    assert rep["estimated_time_s"] is not None
    assert rep["estimated_time_s"] > rep["cut_length_mm"] / 3000.0 * 60.0


def _bad_files(tmp_path, h):
    src = (h.DATA / "ez_forms.dxf").read_bytes()
    files = {}
    files["garbage"] = tmp_path / "garbage.dxf"
    files["garbage"].write_bytes(bytes(range(256)) * 20)
    files["truncated"] = tmp_path / "truncated.dxf"
    files["truncated"].write_bytes(src[: len(src) // 2])
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    doc.modelspace().add_text("hello")
    files["empty"] = tmp_path / "empty.dxf"
    doc.saveas(files["empty"])
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    doc.modelspace().add_line((0, 0), (10, 0), dxfattribs={"layer": "CUT"})
    doc.modelspace().add_line((10, 0), (10, 10), dxfattribs={"layer": "CUT"})
    files["open"] = tmp_path / "open.dxf"
    doc.saveas(files["open"])
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    doc.modelspace().add_lwpolyline([(0, 0), (10, 10), (10, 0), (0, 10)], close=True)
    files["bowtie"] = tmp_path / "bowtie.dxf"
    doc.saveas(files["bowtie"])
    doc = ezdxf.new("R12")
    doc.modelspace().add_circle((10, 10), 5)
    files["nounits"] = tmp_path / "nounits.dxf"
    doc.saveas(files["nounits"])
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    doc.modelspace().add_circle((195, 10), 10)
    files["outside"] = tmp_path / "outside.dxf"
    doc.saveas(files["outside"])
    return files


EXPECT = {
    "garbage": "garbage.dxf: not a DXF file: the first line is not a group code",
    "truncated": "truncated.dxf: truncated DXF",
    "empty": "empty.dxf: empty drawing: no cuttable entities on the selected layers (found 1 TEXT)",
    "open": "open.dxf: no closed contour: 1 open chain(s); the first ends open at (10.000, 10.000) mm at LINE #",
    "nounits": "nounits.dxf: drawing has no units",
    "outside": "outside.dxf: ",
}


@pytest.mark.parametrize("case", sorted(EXPECT))
def test_bad_input_one_line_nonzero_and_old_output_kept(tmp_path, capsys, h, case):
    files = _bad_files(tmp_path, h)
    out = tmp_path / "job.nc"
    out.write_text("previous job\n")
    code, stdout, err = run([files[case], "-o", out, "--report", tmp_path / "r.json"], capsys)
    assert code != 0
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cellctl cam: error: ")
    assert EXPECT[case] in lines[0], lines[0]
    assert out.read_text() == "previous job\n"           # nothing already written is lost
    assert not (tmp_path / "r.json").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".part")]
    if case == "outside":
        assert "leaves the machine envelope: " in lines[0] and "CIRCLE #" in lines[0]


def test_self_intersecting_outline_is_repaired_with_one_line(tmp_path, capsys, h):
    """A figure-eight polyline is cut as its two lobes; the console says so once, with the place."""
    path = _bad_files(tmp_path, h)["bowtie"]
    code, stdout, err = run([path, "-o", tmp_path / "b.nc", "--report", tmp_path / "r.json", "--lead", "none"],
                            capsys)
    assert code == 0, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "repaired: self-intersecting contour at (5.000, 5.000) mm near LWPOLYLINE #" in lines[0]
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["parts"] == 2 and rep["holes"] == 0
    assert rep["cut_length_mm"] == pytest.approx(2 * (10 + 2 * 50 ** 0.5))  # two triangles, analytic


def test_binary_garbage_with_a_dxf_header_is_refused(tmp_path, capsys):
    bad = tmp_path / "bin.dxf"
    bad.write_bytes(b"AutoCAD Binary DXF\r\n\x1a\x00" + bytes(200) + b"EOF\x00")
    code, _, err = run([bad, "-o", tmp_path / "x.nc"], capsys)
    assert code != 0 and "bin.dxf" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("argv,text", [
    (["--units", "furlong"], "unknown unit 'furlong'"),
    (["--kerf", "-1"], "kerf must be >= 0 mm"),
    (["--gap", "0"], "tolerance gap must be > 0 mm"),
    (["--layers", "NOPE"], "no layer named 'nope'"),
])
def test_bad_options_are_one_line_errors(tmp_path, capsys, h, argv, text):
    code, _, err = run([h.DATA / "ez_forms.dxf", "-o", tmp_path / "x.nc", *argv], capsys)
    assert code != 0 and text in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.nc").exists()


def test_missing_file(tmp_path, capsys):
    code, _, err = run([tmp_path / "nope.dxf", "-o", tmp_path / "x.nc"], capsys)
    assert code != 0 and "nope.dxf: no such DXF file" in err


@pytest.mark.parametrize("mode,post", [("laser", "linuxcnc"), ("plasma", "grbl"), ("router", "linuxcnc")])
def test_every_mode_and_post_runs_end_to_end_with_an_estimate(tmp_path, capsys, h, mode, post):
    code, stdout, err = run([h.DATA / "ez_custom_blocks.dxf", "-o", tmp_path / "x.nc", "--mode", mode, "--post",
                             post, "--place", "lower-left", "--report", tmp_path / "r.json"], capsys)
    assert code == 0, err
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["mode"] == mode and rep["post"] == post
    # always estimated: at least the cut and leads at the default profile's feed (mm/min)
    assert rep["estimated_time_s"] is not None
    feed = load_profile(None).cutter.feed
    assert rep["estimated_time_s"] >= (rep["cut_length_mm"] + rep["lead_length_mm"]) / feed * 60.0
