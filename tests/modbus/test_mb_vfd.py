"""VFD spindle control over Modbus RTU beside a GRBL machine: M3/M4/M5 and S drive the VFD and the
stream waits for the spindle to reach speed (GRBL simulator on a pty, VFD on an RTU pty pair)."""

from __future__ import annotations


import pytest

from cellctl.errors import ConfigError, DeviceTimeout
from cellctl.machine import JOB_FINISHED, Job, MachineController
from cellctl.machine.grbl import GrblMachine
from drivers.grbl.program import ProgramLine
from drivers.modbus.link import ModbusLink
from cellctl.machine.spindle_gate import SYNC_LINE, SpindleSegments, VfdGatedMachine
from drivers.modbus.vfd import VfdConfig, VfdSpindle, load_vfd_config
from simulators.grbl.testing import running_simulator

def _lines(text: str) -> list[ProgramLine]:
    return [ProgramLine(t, n) for n, t in enumerate(text.splitlines(), 1) if t]


def test_segments_cut_before_each_spindle_change(mbkit) -> None:
    VFD_PROGRAM = mbkit.VFD_PROGRAM
    segs = SpindleSegments(_lines(VFD_PROGRAM))
    got = []
    while not segs.exhausted:
        got.append([pl.text for pl in segs.segment()])
        got[-1].append(segs.pending)
        segs.pending = None
    assert got == [["G21 G91", "G1 X-4 F1200", SYNC_LINE, (12000.0, 1)],
                   ["M3 S12000", "G1 X-4", "G1 Y-4", SYNC_LINE, (6000.0, 1)],
                   ["S6000", "G1 Y-4", SYNC_LINE, (0.0, 0)],
                   ["M5", "G1 X4", None]]


def test_spindle_settings_file(tmp_path) -> None:
    f = tmp_path / "m.toml"
    f.write_text('[spindle]\nvfd = "rtu:///dev/ttyUSB0?baud=19200&id=2"\nrpm_per_hz = 60\ntolerance = 0.05\n')
    assert load_vfd_config(f) == VfdConfig("rtu:///dev/ttyUSB0?baud=19200&id=2", 60.0, 0.05)
    f.write_text('[spindle]\nvfd = "rtu:///x"\nramp = 3\n')
    with pytest.raises(ConfigError, match=r"m.toml: \[spindle\] unknown key\(s\) ramp"):
        load_vfd_config(f)
    f.write_text("[machine]\n")
    assert load_vfd_config(f) is None


def test_grbl_job_waits_for_the_vfd_at_speed(modbus_sim, mbkit) -> None:
    VFD_PROGRAM = mbkit.VFD_PROGRAM
    vfd_sim = modbus_sim("rtu", vfd_id=2, time_scale=1.0)          # ramp 200 Hz/s: 12,000 rpm in 1 s
    url = vfd_sim.url.split("?")[0] + "?baud=115200&id=2&timeout=0.3"
    spindle = VfdSpindle(ModbusLink(url), VfdConfig(url, tolerance=0.02, timeout=20.0))
    with running_simulator(time_scale=20.0) as grbl:
        lines = _lines(VFD_PROGRAM)
        gate = VfdGatedMachine(GrblMachine(grbl.path), spindle)
        with mbkit.sample_vfd(grbl, vfd_sim) as samples, MachineController(gate) as ctl:
            ctl.start(Job(lines=lines, total=len(lines), name="vfd")).result(10)
            snap = ctl.wait(lambda s: s.job not in ("none", "running", "hold"), timeout=90)
        executed = [tuple(r["end"][:2]) for r in grbl.executed if r["mode"] == "G1"]
    assert snap.job == JOB_FINISHED, snap.message
    assert executed == [(-4, 0), (-8, 0), (-8, -4), (-8, -8), (-4, -8)]   # the sync lines add no motion
    assert snap.lines_acked == len(lines)
    kinds = [e[0] for e in gate.spindle_events]
    assert kinds == ["segment", "spindle", "at speed", "segment", "spindle", "at speed", "segment",
                     "spindle", "at speed", "segment"]
    mbkit.assert_spindle_gated(samples)


def test_spindle_that_never_reaches_speed_times_out(modbus_sim) -> None:
    vfd_sim = modbus_sim("rtu", vfd_id=2, time_scale=1.0)
    vfd_sim.vfd.ramp = 1.0                                          # 1 Hz/s: far too slow
    url = vfd_sim.url.split("?")[0] + "?baud=115200&id=2"
    spindle = VfdSpindle(ModbusLink(url), VfdConfig(url, timeout=0.5))
    spindle.link.connect()
    spindle.set(12000, 1)
    with pytest.raises(DeviceTimeout, match=r"spindle at \d+ rpm, not 12000 rpm after 0.5 s"):
        spindle.wait_at_speed()
    spindle.set(0, 0)
    spindle.link.close()
