"""Interoperability with an independent Modbus master: Debian's mbpoll reads the simulator's status
registers and writes its command register at the addresses docs/modbus.md gives."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from cellctl.modbus_profiles import MotionBlock, encode_block, load_regmap
from drivers.modbus.link import ModbusLink

MBPOLL = shutil.which("mbpoll")
pytestmark = pytest.mark.skipif(MBPOLL is None, reason="mbpoll is not installed (Debian package mbpoll; "
                                                       "`make sysdeps` installs it)")
RMAP = load_regmap()


def _where(sim) -> tuple[list[str], str]:
    if sim.config.tcp is not None:
        host, port = sim.url[len("tcp://"):].split(":")
        return ["-m", "tcp", "-p", port], host
    return ["-m", "rtu", "-b", "115200", "-P", "none", "-o", "1"], sim.url[len("rtu://"):].split("?")[0]


def _run(cmd: list[str]) -> str:
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=20)
    assert out.returncode == 0, f"{' '.join(cmd)}: {out.stdout[-400:]} {out.stderr[-400:]}"
    return out.stdout


def mbpoll_read(sim, typ: str, address: int, count: int = 1) -> dict[int, int]:
    """mbpoll reads ``count`` values of type ``typ`` (4 = 16-bit holding, 4:int = 32-bit high word
    first) from the 0-based ``address``; {address: value} as it printed them."""
    where, target = _where(sim)
    out = _run([MBPOLL, *where, "-a", str(RMAP.device_id), "-0", "-1", "-B", "-t", typ, "-r", str(address),
                "-c", str(count), target])
    return {int(a): int(v) for a, v in re.findall(r"^\[(\d+)\]:\s+(-?\d+)", out, re.M)}


def mbpoll_write(sim, address: int, value: int) -> None:
    where, target = _where(sim)
    _run([MBPOLL, *where, "-a", str(RMAP.device_id), "-0", "-t", "4", "-r", str(address), target, str(value)])


def read(sim, field: str) -> int:
    f = RMAP.status[field]
    return mbpoll_read(sim, "4:int" if f.width == 2 else "4", f.address)[f.address]


@pytest.mark.parametrize("mode", ["tcp", "rtu"])
def test_mbpoll_reads_status_and_writes_commands(modbus_sim, mbkit, mode: str) -> None:
    sim = modbus_sim(mode, time_scale=20.0)
    regs = mbpoll_read(sim, "4", *RMAP.status_span())
    assert regs[RMAP.status["state"].address] == RMAP.states["idle"]
    assert regs[RMAP.status["free"].address] == RMAP.slots == regs[RMAP.status["capacity"].address]
    # queue two blocks with our driver, then let mbpoll start them through the command register
    link = ModbusLink(sim.url)
    blocks = [MotionBlock("line", -10.0, -5.0, 0.0, 1500.0, line=1), MotionBlock("line", -12.345, -20.0, -1.5, 1500.0, line=2)]
    link.write(RMAP.slot_address(1), encode_block(blocks[0], 1, RMAP) + encode_block(blocks[1], 2, RMAP))
    link.close()
    assert read(sim, "accepted") == 2 and read(sim, "free") == RMAP.slots - 2 and read(sim, "executed") == 0
    mbpoll_write(sim, RMAP.control["command"].address, RMAP.commands["start"])
    mbkit.wait_until(lambda: read(sim, "executed") == 2, 30, "mbpoll to see both blocks executed", step=0.2)
    assert read(sim, "state") == RMAP.states["run"]
    # positions are int32 in 0.001 mm, high word first
    assert (read(sim, "x"), read(sim, "y"), read(sim, "z")) == (-12345, -20000, -1500)
    assert read(sim, "line") == 2
    mbpoll_write(sim, RMAP.control["command"].address, RMAP.commands["hold"])
    mbkit.wait_until(lambda: read(sim, "state") == RMAP.states["held"], 20, "held", step=0.2)
    assert sim.cutter.counters.commands == ["start", "hold"]
