"""The program the CAM stage makes from a real DXF, streamed to the Modbus cutter: every block the
G-code interpreter finds in the program executes once, in order, and the cutter's simulated run time
matches cellctl.motion's estimate for the same program; it is slower only when its ring ran dry, which
its planner counts (starvations). The wall-clock figures: bench/modbus_cam_timing.py."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cellctl.cli import main as cellctl_main
from cellctl.gcode import Interpreter
from cellctl.machine import JOB_FINISHED, Job, MachineController
from cellctl.modbus_profiles import encode_block, load_regmap
from cellctl.motion import estimate_time
from cellctl.profile import load_profile
from drivers.grbl.program import read_program
from cellctl.machine.modbus import ModbusMachine
from simulators.modbus.cutter import CutterModel

ROOT = Path(__file__).resolve().parents[2]
DXF = ROOT / "tests" / "data" / "modbus" / "ez_forms.dxf"
TABLE = ROOT / "cellctl" / "profiles" / "modbus_table.toml"


def test_cam_program_streams_exactly_and_on_time(modbus_sim, mbkit, tmp_path) -> None:
    nc, rep = tmp_path / "forms.nc", tmp_path / "cam.json"
    assert cellctl_main(["cam", str(DXF), "-o", str(nc), "--machine", str(TABLE), "--place", "lower-left",
                         "--report", str(rep)]) == 0
    cam_estimate = json.loads(rep.read_text())["estimated_time_s"]   # from the work origin at safe Z
    machine = load_profile(TABLE)
    sim = modbus_sim("tcp", time_scale=100.0, machine=machine, tick=0.002)
    lines = list(read_program(nc))
    backend = ModbusMachine(sim.url, load_regmap(), machine)
    with MachineController(backend) as ctl:
        ctl.start(Job(lines=lines, total=len(lines), name=nc.name)).result(30)
        snap = ctl.wait(lambda s: s.job not in ("none", "running", "hold"), timeout=240)
    assert snap.job == JOB_FINISHED, snap.message
    assert snap.lines_acked == len(lines) and snap.progress == 1.0     # progress without a journal too
    # ground truth from the G-code interpreter over the program text, from the cutter's power-up position
    expected = mbkit.truth(nc.read_text(), (0.0, 0.0, 0.0), machine.work_origin)
    assert sum(m in ("G2", "G3") for _, m, _ in expected) > 100          # the arcs went as arc blocks
    mbkit.assert_log_matches(sim.executed, expected)
    # the model's time for the same program from where the cutter starts (machine 0, 0, 0)
    interp = Interpreter(position=(0.0, 0.0, 0.0), wcs={"G54": machine.work_origin})
    gblocks = [b for pl in lines for b in interp.execute(pl.text, pl.source)]
    estimate = estimate_time(gblocks, machine.kinematics)
    assert estimate == pytest.approx(cam_estimate, rel=0.03)
    # never faster than the model; slower only where the ring ran dry, which the cutter counts
    # (the wall-clock ratio on a loaded machine is measured by bench/modbus_cam_timing.py)
    assert sim.cutter.busy_time >= estimate * 0.995
    if sim.cutter.planner.starvations == 0:
        assert sim.cutter.busy_time == pytest.approx(estimate, rel=0.002)
    # fed by an ideal host (no wall clock), the cutter's executor takes exactly the model's time
    prog = backend.program
    assert prog is not None
    cutter = CutterModel(load_regmap(), machine)
    cutter.command("start")
    seq, pending = 0, list(prog.blocks)
    while pending or cutter.inflight or cutter.ring:
        while pending and cutter.free() > 0:
            seq += 1
            assert cutter.on_write(cutter.rmap.slot_address(seq), encode_block(pending.pop(0), seq, cutter.rmap)) is None
        cutter.tick(0.05)
    assert cutter.planner.starvations == 0
    assert cutter.busy_time == pytest.approx(estimate, rel=0.002)
    assert [r["end"] for r in cutter.executed_records] == [r["end"] for r in sim.executed]
