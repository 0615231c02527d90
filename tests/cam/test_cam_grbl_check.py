"""The GRBL simulator (real pty, real bytes) accepts our G-code in check mode ($C) with zero errors."""

from __future__ import annotations

import pytest
import serial

from cellctl.cam import CamOptions, plan_job
from cellctl.gcode import clean_line
from cellctl.profile import replace
from simulators.grbl import testing as grbl_testing   # the project's own simulator: a broken import fails


@pytest.mark.timeout(240)
@pytest.mark.parametrize("mode,post_opts", [("knife", {"tabs": 2, "kerf": 0.3}), ("laser", {}),
                                            ("plasma", {}), ("router", {"tabs": 1})])
def test_simulator_check_mode_accepts_every_line(h, table, mode, post_opts):
    prof = replace(table, cutter=replace(table.cutter, mode=mode, pierce_delay=0.1,
                                         cut_z=-2.0 if mode == "router" else table.cutter.cut_z))
    res = plan_job(str(h.DATA / "ez_forms.dxf"), prof, CamOptions(place="lower-left", **post_opts))
    lines = [clean_line(ln) for ln in res.gcode.splitlines()]
    lines = [ln for ln in lines if ln]
    assert all(len(ln) <= 80 for ln in lines)
    errors = []
    with grbl_testing.running_simulator(time_scale=50.0) as sim:
        port = serial.Serial(sim.path, 115200, timeout=10.0)
        try:
            assert _command(port, "$C") == "ok"
            for n, ln in enumerate(lines, start=1):
                reply = _command(port, ln)
                if reply != "ok":
                    errors.append((n, ln, reply))
            # control: the simulator does reject a bad arc in check mode
            assert (_command(port, "G2 X1 Y1 I0 J0") or "").startswith("error:")
        finally:
            port.close()
    assert errors == []


def _reply(port: serial.Serial, _: str) -> str | None:
    """The next non-empty line from the controller (blocking readline, returns on the newline)."""
    while True:
        raw = port.readline()
        if not raw:
            return None
        text = raw.strip().decode("ascii", "replace")
        if text:
            return text


def _command(port: serial.Serial, line: str) -> str | None:
    """Send-response: the ``ok`` / ``error:N`` for one line (other messages skipped)."""
    port.write((line + "\n").encode())
    while True:
        text = _reply(port, line)
        if text is None or text == "ok" or text.startswith(("error:", "ALARM:")):
            return text
