"""Issue 14's acceptance run over every real drawing: a 1300 x 900 mm table, ``--place lower-left``,
``--cut-open``. Each file either converts — to G-code the GRBL simulator's parser accepts in check
mode ($C, real pty) and that cuts no stretch of path twice (traced by the core interpreter, not by
the code that wrote it) — or is refused with one line naming the file and what is wrong."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import serial
import shapely

from cellctl.cam import CamOptions, plan_job
from cellctl.errors import CellError
from cellctl.gcode import clean_line
from cellctl.profile import load_profile

grbl_testing = pytest.importorskip("simulators.grbl.testing")

# file -> None (converts) or the text of its one-line refusal (units unknown: the operator must say)
EXPECT = {
    "ez_1_polylines.dxf": "read in mm it would be 224.0 x 200.0 mm and fit",  # metres: 224 m wide
    "ez_3_us_main.dxf": None,
    "ez_AC1003_LINE_Example.dxf": "drawing has no units",
    "ez_Leica_Disto_S910.dxf": "drawing has no units",
    "ez_POLI-ALL210_12.DXF": "drawing has no units",
    "ez_bin_dxf_r12.dxf": "drawing has no units",
    "ez_cc_dxflib.dxf": "drawing has no units",
    "ez_custom_blocks.dxf": None,
    "ez_duplicate_handles.dxf": "drawing has no units",
    "ez_forms.dxf": None,
    "ez_hatches_2.dxf": "units: inches, from $INSUNITS = 1",                 # 3.5 m wide in inches
    "ez_issue1106.dxf": "drawing has no units",
    "ez_no_layouts.dxf": None,
    "ez_recover01.dxf": "drawing has no units",
}


def test_every_file_is_listed(h):
    assert sorted(p.name for p in h.DATA.glob("*") if p.suffix.lower() == ".dxf") == sorted(EXPECT)


def _runs_cut_once(runs) -> None:
    """No stretch cut twice: the union of the traced cut paths is as long as their sum."""
    lines = [shapely.LineString(r.points) for r in runs if len(r.points) >= 2]
    total = sum(ln.length for ln in lines)
    union = shapely.unary_union(lines).length
    assert union == pytest.approx(total, rel=2e-3, abs=0.05)


def _check_mode(lines: list[str]) -> list[tuple[int, str, str]]:
    """Stream ``lines`` to the simulator in check mode (character counting), return every error."""
    errors = []
    with grbl_testing.running_simulator(time_scale=50.0) as sim:
        port = serial.Serial(sim.path, 115200, timeout=10.0)
        try:
            port.write(b"$C\n")
            while port.readline().strip() != b"ok":  # [MSG:Enabled], then ok
                pass
            inflight: list[tuple[int, int]] = []
            for n, ln in enumerate(lines, start=1):
                data = (ln + "\n").encode()
                while inflight and sum(k for _, k in inflight) + len(data) > 120:
                    _reply(port, inflight, lines, errors)
                port.write(data)
                inflight.append((n, len(data)))
            while inflight:
                _reply(port, inflight, lines, errors)
        finally:
            port.close()
    return errors


def _reply(port, inflight, lines, errors) -> None:
    raw = port.readline().strip().decode("ascii", "replace")
    assert raw, "the simulator stopped answering"
    if raw == "ok" or raw.startswith(("error:", "ALARM:")):
        n, _ = inflight.pop(0)
        if raw != "ok":
            errors.append((n, lines[n - 1], raw))


@pytest.mark.slow
@pytest.mark.timeout(300)
@pytest.mark.parametrize("name", sorted(EXPECT))
def test_real_drawing_converts_for_grbl_or_is_refused_in_one_line(name, h):
    table = load_profile(h.TABLE.parent / "table_1300x900.toml")
    opt = CamOptions(place="lower-left", cut_open=True, lead="none")
    expect = EXPECT[name]
    if expect is not None:
        with pytest.raises(CellError) as ei:
            plan_job(str(h.DATA / name), table, opt)
        msg = str(ei.value)
        assert expect in msg and name in msg and "\n" not in msg
        if "has no units" not in msg:
            return
        opt = replace(opt, units="mm")  # the operator answers; then it converts or is refused in one line
        try:
            res = plan_job(str(h.DATA / name), table, opt)
        except CellError as err:
            assert name in str(err) and "\n" not in str(err) and "leaves the machine envelope" in str(err)
            return
    else:
        res = plan_job(str(h.DATA / name), table, opt)
    runs = h.trace(res.gcode, table)
    assert runs
    _runs_cut_once(runs)
    env = table.work_envelope()
    allp = np.vstack([r.points for r in runs])
    assert env.x[0] <= allp[:, 0].min() and allp[:, 0].max() <= env.x[1]
    assert env.y[0] <= allp[:, 1].min() and allp[:, 1].max() <= env.y[1]
    lines = [ln for ln in (clean_line(x) for x in res.gcode.splitlines()) if ln]
    assert _check_mode(lines) == []
