"""Interoperability with an independent Modbus master: Debian's mbpoll writes two ring slots, starts and
holds them through the command register, and reads the status registers -- every address, layout and
code taken literally from docs/modbus.md's table of the default map, none from cellctl's register-map
code. mbpoll is a test dependency (``make sysdeps`` installs it): without it this test fails."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

MBPOLL = shutil.which("mbpoll")

# docs/modbus.md, "The default map": 0-based holding registers, 32-bit values high word first
DEVICE_ID = 1
COMMAND = 0                                  # control.command: 1 start, 2 hold
STATE, ALARM, EXECUTED, ACCEPTED, FREE = 10, 11, 12, 14, 16
X, Y, Z, LINE, CAPACITY = 18, 20, 22, 24, 29
IDLE, RUN, HELD = 0, 1, 3
RING, STRIDE, SLOTS = 100, 21, 32            # slot k starts at 100 + 21 k
KIND_LINE = 2


@pytest.fixture(autouse=True)
def need_mbpoll() -> None:
    if MBPOLL is None:
        pytest.fail("mbpoll is not installed: it is a test dependency (Debian package mbpoll; `make sysdeps` "
                    "installs it as root)")


def words32(value: int) -> list[int]:
    """A signed or unsigned 32-bit integer as two registers, high word first."""
    v = value & 0xFFFFFFFF
    return [v >> 16, v & 0xFFFF]


def slot(seq: int, x_um: int, y_um: int, z_um: int, feed_tenths: int, line: int) -> list[int]:
    """One 21-register line block, laid out as docs/modbus.md's slot table says."""
    regs = words32(seq) + [KIND_LINE, 0] + words32(x_um) + words32(y_um) + words32(z_um) + words32(feed_tenths)
    regs += [0] + words32(0) + words32(0) + [0] + words32(line) + [0]
    assert len(regs) == STRIDE
    return regs


def _where(sim) -> tuple[list[str], str]:
    if sim.config.tcp is not None:
        host, port = sim.url[len("tcp://"):].split(":")
        return ["-m", "tcp", "-p", port], host
    return ["-m", "rtu", "-b", "115200", "-P", "none", "-o", "1"], sim.url[len("rtu://"):].split("?")[0]


def _run(cmd: list[str]) -> str:
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=20)
    assert out.returncode == 0, f"{' '.join(cmd)}: {out.stdout[-400:]} {out.stderr[-400:]}"
    return out.stdout


def mbpoll_read(sim, address: int, count: int = 1, int32: bool = False) -> dict[int, int]:
    """mbpoll reads ``count`` 16-bit registers (or 32-bit values, high word first) from the 0-based
    ``address``; {address: value} as it printed them."""
    where, target = _where(sim)
    out = _run([MBPOLL, *where, "-a", str(DEVICE_ID), "-0", "-1", "-B", "-t", "4:int" if int32 else "4",
                "-r", str(address), "-c", str(count), target])
    return {int(a): int(v) for a, v in re.findall(r"^\[(\d+)\]:\s+(-?\d+)", out, re.M)}


def mbpoll_write(sim, address: int, values: list[int]) -> None:
    where, target = _where(sim)
    _run([MBPOLL, *where, "-a", str(DEVICE_ID), "-0", "-t", "4", "-r", str(address), target,
          *[str(v) for v in values]])


def read(sim, address: int, int32: bool = False) -> int:
    return mbpoll_read(sim, address, int32=int32)[address]


@pytest.mark.parametrize("mode", ["tcp", "rtu"])
def test_mbpoll_reads_status_and_writes_commands(modbus_sim, mbkit, mode: str) -> None:
    sim = modbus_sim(mode, time_scale=20.0)
    regs = mbpoll_read(sim, STATE, CAPACITY - STATE + 1)
    assert regs[STATE] == IDLE and regs[ALARM] == 0
    assert regs[FREE] == SLOTS == regs[CAPACITY]
    # two line blocks into slots 0 and 1 in one FC16 write, then start them through the command register
    mbpoll_write(sim, RING, slot(1, -10000, -5000, 0, 15000, 1) + slot(2, -12345, -20000, -1500, 15000, 2))
    assert read(sim, ACCEPTED, True) == 2 and read(sim, FREE) == SLOTS - 2 and read(sim, EXECUTED, True) == 0
    mbpoll_write(sim, COMMAND, [1])
    mbkit.wait_until(lambda: read(sim, EXECUTED, True) == 2, 30, "mbpoll to see both blocks executed", step=0.2)
    assert read(sim, STATE) == RUN
    # positions are int32 in 0.001 mm, high word first
    assert (read(sim, X, True), read(sim, Y, True), read(sim, Z, True)) == (-12345, -20000, -1500)
    assert read(sim, LINE, True) == 2
    mbpoll_write(sim, COMMAND, [2])
    mbkit.wait_until(lambda: read(sim, STATE) == HELD, 20, "held", step=0.2)
    assert sim.cutter.counters.commands == ["start", "hold"]
    assert [r["end"] for r in sim.executed] == [[-10.0, -5.0, 0.0], [-12.345, -20.0, -1.5]]
    assert [r["feed"] for r in sim.executed] == [1500.0, 1500.0]
