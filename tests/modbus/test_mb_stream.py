"""Streaming G-code to the Modbus cutter over TCP and RTU: the executed log equals the program,
through every injected fault."""

from __future__ import annotations

from dataclasses import replace

import pytest

from cellctl.errors import EnvelopeError

from cellctl.job.journal import JobJournal, read_journal
from cellctl.machine import JOB_FINISHED, Job, MachineController
from cellctl.modbus_profiles import load_regmap
from cellctl.profile import Envelope, load_profile
from drivers.grbl.program import ProgramLine
from drivers.modbus.link import ModbusExceptionResponse, ModbusLink
from cellctl.machine.modbus import ModbusMachine
from drivers.modbus.streamer import ModbusStreamer

RMAP = load_regmap()


def zigzag(n: int) -> str:
    """A work-coordinate program of ``n`` short cuts (mm): many more blocks than ring slots."""
    out = ["G21 G90 G54", "G0 Z1", "G0 X5 Y5", "G1 Z-1 F600"]
    for k in range(n):
        out.append(f"G1 X{5 + (k % 2) * 3} Y{5 + 0.5 * (k + 1):.1f} F3000")
    out += ["G0 Z5"]
    return "\n".join(out) + "\n"


@pytest.mark.parametrize("mode", ["tcp", "rtu"])
def test_stream_through_the_machine_controller(modbus_sim, mbkit, tmp_path, mode: str) -> None:
    sim = modbus_sim(mode, time_scale=100.0)
    journal = JobJournal(tmp_path / "job", header={"program": "PROGRAM"})
    lines = [ProgramLine(t, n) for n, t in mbkit.program_lines()]
    backend = ModbusMachine(sim.url, job_dir=tmp_path / "job")
    with MachineController(backend) as ctl:
        ctl.start(Job(lines=lines, total=len(lines), name="PROGRAM", observer=journal)).result(10)
        snap = ctl.wait(lambda s: s.job not in ("none", "running", "hold"), timeout=120)
    journal.close()
    assert snap.job == JOB_FINISHED, snap.message
    assert snap.lines_acked == len(lines) and snap.progress == 1.0
    mbkit.assert_log_matches(sim.executed, mbkit.truth())        # truth: the interpreter over the text
    assert sim.cutter.counters.rejected == 0
    summary = read_journal(tmp_path / "job")
    assert summary.ended == JOB_FINISHED and summary.last_acked == lines[-1].source
    assert summary.acked_count == len(lines)
    # the spindle and coolant outputs ran in program order: M3 S10000, M8, M5 M9
    assert sim.cutter.spindle == 0 and sim.cutter.aux == 0


FAULTS = [
    ("tcp", "drop", {"drop_after_blocks": 40}),
    ("tcp", "stall", {"stall_after_blocks": (30, 1.2)}),
    ("tcp", "exception-transient", {"exception_after_blocks": (25, 4, 3)}),
    ("tcp", "busy", {"exception_after_blocks": (50, 6, 4)}),
    ("rtu", "stall", {"stall_after_blocks": (30, 1.2)}),
    ("rtu", "crc", {"corrupt_crc_after_blocks": (20, 3)}),
    ("rtu", "exception-transient", {"exception_after_blocks": (45, 4, 2)}),
]


@pytest.mark.parametrize("mode,name,fault", FAULTS, ids=[f"{m}-{n}" for m, n, _ in FAULTS])
def test_every_fault_nothing_lost_nothing_doubled(modbus_sim, mbkit, mode: str, name: str, fault: dict) -> None:
    sim = modbus_sim(mode, time_scale=200.0)
    for k, v in fault.items():
        setattr(sim.faults, k, v)
    prog = mbkit.make_program(zigzag(90))
    assert len(prog.blocks) > 2 * RMAP.slots
    link = ModbusLink(sim.url.replace("?", "?timeout=0.3&") if "?" in sim.url else sim.url + "?timeout=0.3")
    s = ModbusStreamer(link, RMAP, prog.blocks)
    report = s.run(s.begin(job_id=11))
    link.close()
    assert sim.faults.fired, "the fault never fired"
    assert report.state == "done" and report.executed == len(prog.blocks)
    mbkit.assert_log_matches(sim.executed, mbkit.truth(zigzag(90)))
    c = link.counters
    if name == "drop":
        assert c.lost >= 1 and c.reconnects >= 1
    elif name in ("stall", "crc"):
        assert c.timeouts >= (3 if name == "crc" else 1)
    elif name == "busy":
        assert c.busy == 4
    else:
        assert c.exceptions == fault["exception_after_blocks"][2]


def test_a_permanent_exception_is_one_clear_error(modbus_sim, mbkit) -> None:
    sim = modbus_sim("tcp")
    sim.faults.exception_after_blocks = (10, 2, 1)
    prog = mbkit.make_program(zigzag(40))
    link = ModbusLink(sim.url)
    s = ModbusStreamer(link, RMAP, prog.blocks)
    with pytest.raises(ModbusExceptionResponse, match=r"tcp://127\.0\.0\.1:\d+: .*exception 2 \(illegal data address\)"):
        s.run(s.begin(job_id=3))
    link.close()


def test_envelope_pre_check_sends_nothing(modbus_sim) -> None:
    sim = modbus_sim("tcp")
    text = "G21 G90 G54\nG0 X10 Y10\nG1 X250 F2000\nG1 X20\n"   # X250 work = +50 machine: outside
    lines = [ProgramLine(t, n) for n, t in enumerate(text.splitlines(), 1)]
    with MachineController(ModbusMachine(sim.url)) as ctl:
        with pytest.raises(EnvelopeError, match=r"bad:3: move leaves the travel envelope \(X 50\.000 > 0\.000"):
            ctl.start(Job(lines=lines, total=len(lines), name="bad")).result(10)
    assert sim.cutter.accepted == 0


def test_stream_stops_on_a_controller_alarm(modbus_sim) -> None:
    # the controller's own envelope is smaller than the one the driver's machine profile says
    small = replace(load_profile(), envelope=Envelope(x=(-100.0, 0.0), y=(-200.0, 0.0), z=(-200.0, 0.0)))
    sim = modbus_sim("tcp", machine=small)
    text = "G21 G90 G54\nG0 X150 Y10\nG1 X20 F2000\n"          # X150 work = -50 machine; X20 = -180: outside
    lines = [ProgramLine(t, n) for n, t in enumerate(text.splitlines(), 1)]
    with MachineController(ModbusMachine(sim.url)) as ctl:
        ctl.start(Job(lines=lines, total=len(lines), name="bad")).result(10)
        snap = ctl.wait(lambda s: s.job not in ("none", "running", "hold"), timeout=60)
    assert snap.job == "alarm" and snap.last_alarm is not None and snap.last_alarm.code == RMAP.alarms["envelope"]
    assert "line 3" in snap.message and snap.state == "Alarm"
    # like Grbl's soft limits the alarm comes when the block arrives: what was queued is dropped
    assert [r["line"] for r in sim.executed] == [] and sim.cutter.state == "alarm"
    assert small.envelope.contains(sim.cutter.status().position)


def test_a_frozen_controller_is_noticed_by_its_heartbeat(modbus_sim, mbkit) -> None:
    sim = modbus_sim("tcp", time_scale=20.0)
    sim.faults.freeze_after_blocks = 20          # the PLC program halts; Modbus still answers
    text = zigzag(60)
    lines = [ProgramLine(t, n) for n, t in mbkit.program_lines(text)]
    backend = ModbusMachine(sim.url)
    with MachineController(backend) as ctl:
        ctl.start(Job(lines=lines, total=len(lines), name="zigzag")).result(10)
        snap = ctl.wait(lambda s: s.job not in ("none", "running", "hold"), timeout=60)
    assert sim.faults.fired and snap.job == "error"
    assert "heartbeat stuck" in snap.message and "program is not running" in snap.message


def test_hold_resume_stop_through_the_controller(modbus_sim, mbkit) -> None:
    sim = modbus_sim("tcp", time_scale=10.0)
    text = zigzag(80)
    lines = [ProgramLine(t, n) for n, t in mbkit.program_lines(text)]
    with MachineController(ModbusMachine(sim.url)) as ctl:
        ctl.start(Job(lines=lines, total=len(lines), name="zigzag")).result(10)
        ctl.wait(lambda s: s.lines_acked >= 8, timeout=60)
        ctl.hold().result(10)
        held = ctl.wait(lambda s: s.job == "hold" and s.state == "Hold:0", timeout=30)
        n_held = len(sim.executed)
        ctl.wait(lambda s: s.mpos == held.mpos and s.state == "Hold:0", timeout=5)
        assert len(sim.executed) <= n_held + 1          # nothing more completes while held
        ctl.resume().result(10)
        ctl.wait(lambda s: s.job == "running" and s.mpos != held.mpos, timeout=30)
        ctl.stop().result(10)
        snap = ctl.wait(lambda s: s.job not in ("running", "hold"), timeout=30)
    assert snap.job == "stopped" and "stopped after" in snap.message
    assert sim.cutter.state == "idle" and sim.cutter.free() == RMAP.slots
    done = len(sim.executed)
    expected = mbkit.truth(text)
    assert 0 < done < len(expected)
    mbkit.assert_log_matches(sim.executed, expected[:done])
