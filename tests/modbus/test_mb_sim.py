"""The Modbus cutter simulator over a real pymodbus client: ring, commands, status, alarms, faults."""

from __future__ import annotations

import os
import select
import time

import pytest
import serial
from pymodbus.client import ModbusSerialClient, ModbusTcpClient

from cellctl.modbus_profiles import MotionBlock, decode_status, encode_block, load_regmap

RMAP = load_regmap()
ID = RMAP.device_id


def client_for(sim):
    if sim.config.tcp is not None:
        host, port = sim.url[len("tcp://"):].split(":")
        c = ModbusTcpClient(host, port=int(port), timeout=1.0, retries=0)
    else:
        c = ModbusSerialClient(sim.url[len("rtu://"):].split("?")[0], baudrate=115200, timeout=1.0, retries=0)
    assert c.connect()
    return c


def status(c):
    lo, n = RMAP.status_span()
    r = c.read_holding_registers(lo, count=n, device_id=ID)
    assert not r.isError(), r
    return decode_status(r.registers, RMAP)


def write_blocks(c, blocks, first_seq):
    regs = []
    for k, b in enumerate(blocks):
        regs += encode_block(b, first_seq + k, RMAP)
    return c.write_registers(RMAP.slot_address(first_seq), regs, device_id=ID)


def cmd(c, name):
    r = c.write_register(RMAP.control["command"].address, RMAP.commands[name], device_id=ID)
    assert not r.isError(), r


@pytest.mark.parametrize("mode", ["tcp", "rtu"])
def test_ring_accepts_in_sequence_only(modbus_sim, mode: str) -> None:
    sim = modbus_sim(mode)
    c = client_for(sim)
    st = status(c)
    assert (st.state, st.executed, st.accepted, st.free, st.capacity) == ("idle", 0, 0, 32, 32)
    blocks = [MotionBlock("line", -1.0 * (k + 1), -2.0, 0.0, 600.0, line=10 + k) for k in range(5)]
    assert not write_blocks(c, blocks[:3], 1).isError()
    assert not write_blocks(c, blocks[:3], 1).isError()          # a repeated write is ignored
    assert status(c).accepted == 3 and status(c).free == 29
    gap = write_blocks(c, blocks[4:5], 5)                           # seq 5 before seq 4: a gap
    assert gap.isError() and gap.exception_code == 3
    wrong = c.write_registers(RMAP.slot_address(4) + 1, encode_block(blocks[3], 4, RMAP), device_id=ID)
    assert wrong.isError() and wrong.exception_code == 2           # not slot aligned
    ro = c.write_register(RMAP.status["state"].address, 1, device_id=ID)
    assert ro.isError() and ro.exception_code == 2                 # status is read-only
    assert not write_blocks(c, blocks[3:5], 4).isError()
    st = status(c)
    assert (st.accepted, st.free, st.write_index, st.executed) == (5, 27, 5, 0)   # idle: nothing runs
    assert sim.cutter.counters.duplicates == 3
    c.close()


def test_full_ring_answers_busy_and_execution_frees_it(modbus_sim, mbkit) -> None:
    sim = modbus_sim("tcp", time_scale=20.0)
    c = client_for(sim)
    blocks = [MotionBlock("line", -0.5 * (k % 2), -0.1 * k, 0.0, 3000.0, line=k + 1) for k in range(33)]
    for s in range(0, 32, 4):
        assert not write_blocks(c, blocks[s:s + 4], s + 1).isError()
    busy = write_blocks(c, blocks[32:33], 33)
    assert busy.isError() and busy.exception_code == 6
    cmd(c, "start")
    mbkit.wait_until(lambda: status(c).free > 0, 20, "a free slot")
    assert not write_blocks(c, blocks[32:33], 33).isError()
    mbkit.wait_until(lambda: status(c).executed == 33, 30, "all 33 blocks executed")
    assert [r["line"] for r in sim.executed] == list(range(1, 34))
    hb = status(c).heartbeat
    mbkit.wait_until(lambda: status(c).heartbeat != hb, 5, "the heartbeat to move")
    c.close()


def test_hold_resume_stop(modbus_sim, mbkit) -> None:
    sim = modbus_sim("tcp", time_scale=5.0)
    c = client_for(sim)
    blocks = [MotionBlock("line", -150.0, 0.0, 0.0, 300.0, line=1), MotionBlock("line", -150.0, -150.0, 0.0, 300.0, line=2)]
    assert not write_blocks(c, blocks, 1).isError()
    cmd(c, "start")
    mbkit.wait_until(lambda: status(c).position[0] < -2.0, 20, "motion")
    cmd(c, "hold")
    st = mbkit.wait_until(lambda: (s := status(c)).state == "held" and s, 20, "held")
    time.sleep(0.3)
    assert status(c).position == st.position                     # stopped in the hold
    cmd(c, "resume")
    mbkit.wait_until(lambda: status(c).position[0] < st.position[0] - 1.0, 20, "motion after resume")
    cmd(c, "stop")
    st = mbkit.wait_until(lambda: (s := status(c)).state == "idle" and s, 10, "idle after stop")
    assert st.free == 32 and st.executed == 0 and sim.executed == []  # the blocks were dropped
    pos = st.position
    time.sleep(0.2)
    assert status(c).position == pos
    c.close()


def test_envelope_alarm_and_reset(modbus_sim) -> None:
    sim = modbus_sim("tcp")
    c = client_for(sim)
    ok = MotionBlock("line", -10.0, -10.0, 0.0, 600.0, line=7)
    outside = MotionBlock("line", 5.0, -10.0, 0.0, 600.0, line=8)     # X > 0: outside -200..0
    assert not write_blocks(c, [ok, outside], 1).isError()
    st = status(c)
    assert st.state == "alarm" and st.alarm == RMAP.alarms["envelope"] and st.line == 8 and st.free == 32
    refused = write_blocks(c, [ok], 3)
    assert refused.isError() and refused.exception_code == 6      # nothing accepted in alarm
    cmd(c, "start")
    assert status(c).state == "alarm"
    cmd(c, "reset_alarm")
    assert status(c).state == "idle" and status(c).alarm == 0
    assert sim.executed == []
    c.close()


def _rtu_frame(dev: int) -> bytes:
    from pymodbus.framer import FramerRTU
    pdu = bytes([dev, 3, 0, 10, 0, 2])
    crc = FramerRTU.compute_CRC(pdu)
    return pdu + crc.to_bytes(2, "big")


def _answer(port: serial.Serial, frame: bytes, wait: float) -> bytes:
    port.reset_input_buffer()
    port.write(frame)
    deadline = time.monotonic() + wait
    got = b""
    while time.monotonic() < deadline:
        r, _, _ = select.select([port.fileno()], [], [], 0.05)
        if r:
            got += os.read(port.fileno(), 256)
    return got


def test_rtu_unknown_device_ids_get_no_answer(modbus_sim) -> None:
    sim = modbus_sim("rtu", vfd_id=2)
    port = serial.Serial(sim.url[len("rtu://"):].split("?")[0], 115200, timeout=0)
    try:
        assert _answer(port, _rtu_frame(ID), 0.5)[:3] == bytes([ID, 3, 4])    # ours: answered
        assert _answer(port, _rtu_frame(2), 0.5)[:3] == bytes([2, 3, 4])      # the VFD: answered
        for dev in (3, 5, 17, 247):
            assert _answer(port, _rtu_frame(dev), 0.4) == b"", f"device {dev} answered"
        assert sim.faults.silenced >= 4
        assert _answer(port, _rtu_frame(ID), 0.5)[:3] == bytes([ID, 3, 4])    # and the bus still works
    finally:
        port.close()


def test_vfd_on_the_bus_and_driven_by_the_program(modbus_sim, mbkit) -> None:
    sim = modbus_sim("rtu", vfd_id=2, time_scale=10.0)
    c = client_for(sim)
    assert not c.write_register(0x0201, 2000, device_id=2).isError()      # 200.0 Hz
    assert not c.write_coil(0x49, True, device_id=2).isError()            # run forward
    freqs = []
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        freqs.append(c.read_input_registers(0, count=1, device_id=2).registers[0])
        if freqs[-1] == 2000:
            break
    assert freqs[-1] == 2000 and freqs == sorted(freqs) and len(set(freqs)) > 2   # it ramped up
    assert c.read_coils(0x49, count=1, device_id=2).bits[0]
    assert not c.write_coil(0x4B, True, device_id=2).isError()            # stop
    mbkit.wait_until(lambda: c.read_input_registers(0, count=1, device_id=2).registers[0] == 0, 10, "spin down")
    # the cutter's program drives the same VFD: an output block with the spindle on at 9000 rpm
    out = MotionBlock("output", spindle=9000.0, aux=1, line=3)
    mv = MotionBlock("line", -5.0, 0.0, 0.0, 600.0, spindle=9000.0, aux=1, line=4)
    assert not write_blocks(c, [out, mv], 1).isError()
    cmd(c, "start")
    mbkit.wait_until(lambda: c.read_input_registers(0, count=1, device_id=2).registers[0] == 1500, 10, "150 Hz")
    assert status(c).spindle == 9000
    c.close()


def test_rtu_on_an_existing_port(tmp_path) -> None:
    """--rtu with an existing serial device opens it (here one end of a pty pair joined like socat's)."""
    from simulators.modbus import ModbusCutterSimulator, SimConfig, VirtualLine

    with VirtualLine(baud=None) as line:
        sim = ModbusCutterSimulator(SimConfig(rtu=line.server_path, baud=115200))
        url = sim.start()
        try:
            assert sim.line is None and url.startswith(f"rtu://{line.server_path}?")
            c = ModbusSerialClient(line.client_path, baudrate=115200, timeout=1.0, retries=0)
            assert c.connect()
            assert status(c).capacity == RMAP.slots
            c.close()
        finally:
            sim.stop()
