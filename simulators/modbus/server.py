"""The Modbus cutter simulator: :class:`CutterModel` (and optionally a VFD) on a real pymodbus server.

TCP on 127.0.0.1 (never 0.0.0.0 unless asked) or RTU on a pseudo-terminal (a :class:`VirtualLine`
pair that paces bytes at the baud rate, or an existing port path). The server runs its own asyncio
loop in a thread; the controller ticks every ``tick`` s of real time, advancing ``tick * time_scale``
s of simulated time. On RTU, requests for device ids that are not ours get no answer.
"""

from __future__ import annotations

import asyncio
import json
import logging
import socket
import stat
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from pymodbus.constants import ExcCodes
from pymodbus.framer import FramerType
from pymodbus.pdu import ModbusPDU
from pymodbus.server import ModbusSerialServer, ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

from cellctl.errors import ConfigError, DeviceError
from cellctl.modbus_profiles import RegisterMap, load_regmap
from cellctl.profile import MachineProfile, load_profile
from simulators.modbus.cutter import ILLEGAL_FUNCTION, CutterModel
from simulators.modbus.line import VirtualLine
from simulators.modbus.vfd import REGISTER_COUNT as VFD_REGISTERS
from simulators.modbus.vfd import VfdModel

log = logging.getLogger("cellctl.sim.modbus")


@dataclass
class Faults:
    """Faults to inject, armed at run time; ``after_blocks`` counts accepted blocks.

    ``drop_after_blocks``: close every TCP connection once that many blocks were accepted.
    ``stall_after_blocks = (K, T)``: after K blocks, answer nothing for T s.
    ``exception_after_blocks = (K, code, n)``: after K blocks, answer the next n requests with ``code``.
    ``corrupt_crc_after_blocks = (K, n)``: after K blocks, corrupt the CRC of the next n RTU replies.
    ``freeze_after_blocks``: after K blocks the controller's program stops (no motion, no heartbeat)
    while its Modbus interface still answers, like a PLC halted in a fault.
    """

    drop_after_blocks: int | None = None
    stall_after_blocks: tuple[int, float] | None = None
    exception_after_blocks: tuple[int, int, int] | None = None
    corrupt_crc_after_blocks: tuple[int, int] | None = None
    freeze_after_blocks: int | None = None
    # live state
    frozen: bool = False
    stall_until: float = 0.0
    exceptions_left: int = 0
    exception_code: int = 4
    corrupt_left: int = 0
    fired: list[str] = field(default_factory=list)
    silenced: int = 0      # requests left unanswered (stall or foreign device id)


@dataclass
class SimConfig:
    """How to run the simulator. ``tcp = (host, port)`` (port 0: pick a free one) or ``rtu`` path."""

    tcp: tuple[str, int] | None = None
    rtu: str | None = None
    baud: int = 19200
    parity: str = "N"
    pace: bool = True                 # RTU: deliver bytes at the baud rate
    device_id: int | None = None      # default: the register map's
    vfd_id: int | None = None         # also serve an H100-style VFD at this id
    regmap: RegisterMap | None = None
    machine: MachineProfile | None = None
    time_scale: float = 1.0
    tick: float = 0.01                # s of real time between controller ticks
    executed_log: str | Path | None = None


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port nobody listens on right now."""
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class ModbusCutterSimulator:
    """Start with :meth:`start` (returns the link URL the driver opens), stop with :meth:`stop`."""

    def __init__(self, config: SimConfig | None = None) -> None:
        self.config = cfg = config or SimConfig(tcp=("127.0.0.1", 0))
        if (cfg.tcp is None) == (cfg.rtu is None):
            raise ConfigError("modbus simulator: give exactly one of a TCP address or an RTU port")
        if cfg.time_scale <= 0:
            raise ConfigError(f"modbus simulator: time scale must be positive, got {cfg.time_scale}")
        self.rmap = cfg.regmap or load_regmap()
        self.machine = cfg.machine or load_profile()
        self.device_id = cfg.device_id or self.rmap.device_id
        if cfg.vfd_id == self.device_id:
            raise ConfigError(f"modbus simulator: VFD id {cfg.vfd_id} is the cutter's id")
        self.faults = Faults()
        self.vfd = VfdModel() if cfg.vfd_id else None
        self._log_file: IO[str] | None = None
        self.cutter = CutterModel(self.rmap, self.machine, on_executed=self._log_executed,
                                  on_spindle=self.vfd.drive_from_program if self.vfd else None)
        self.line: VirtualLine | None = None
        self.url = ""
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._server: ModbusTcpServer | ModbusSerialServer | None = None
        self._stop_event: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self.lock = threading.Lock()   # held while the model changes; take it to read the model

    # --- lifecycle ----------------------------------------------------------------------------

    def start(self) -> str:
        """Start serving; returns ``tcp://HOST:PORT`` or ``rtu://PATH?baud=B&id=N``."""
        cfg = self.config
        if cfg.executed_log:
            try:
                self._log_file = open(cfg.executed_log, "a", encoding="utf-8")  # noqa: SIM115
            except OSError as err:
                raise ConfigError(f"{cfg.executed_log}: cannot open executed log: {err.strerror}") from err
        port_path = ""
        if cfg.tcp is not None:
            host, port = cfg.tcp
            self._tcp = (host, port or free_tcp_port(host))
            self.url = f"tcp://{self._tcp[0]}:{self._tcp[1]}"
        else:
            assert cfg.rtu is not None
            path = Path(cfg.rtu)
            if path.exists() and not path.is_symlink() and stat.S_ISCHR(path.stat().st_mode):
                port_path = str(path)          # an existing port (e.g. one end of a socat pair)
                client = str(path)
            else:
                self.line = VirtualLine(cfg.baud if cfg.pace else None, cfg.parity, link=path)
                client = self.line.start()
                port_path = self.line.server_path
            self.url = f"rtu://{client}?baud={cfg.baud}&parity={cfg.parity}&id={self.device_id}"
        self._thread = threading.Thread(target=self._run, args=(port_path,), daemon=True, name="modbus-sim")
        self._thread.start()
        if not self._ready.wait(10.0) or self._error is not None:
            self.stop()
            raise DeviceError(f"modbus simulator could not start on {self.url}: {self._error}")
        return self.url

    def stop(self) -> None:
        """Stop the server and the line; flushes the executed log."""
        if self._loop is not None and self._stop_event is not None:
            self._loop.call_soon_threadsafe(self._stop_event.set)
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        if self.line is not None:
            self.line.stop()
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None

    def __enter__(self) -> ModbusCutterSimulator:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self, port_path: str) -> None:
        try:
            asyncio.run(self._main(port_path))
        except BaseException as err:  # noqa: BLE001 - reported to start()
            self._error = err
            self._ready.set()

    async def _main(self, port_path: str) -> None:
        self._loop = asyncio.get_running_loop()
        self._stop_event = asyncio.Event()
        devices = [SimDevice(id=self.device_id, action=self._cutter_action,
                             simdata=[SimData(0, count=self.rmap.register_count(), datatype=DataType.REGISTERS)])]
        if self.vfd is not None and self.config.vfd_id:
            devices.append(SimDevice(id=self.config.vfd_id, action=self._vfd_action,
                                     simdata=[SimData(0, count=VFD_REGISTERS, datatype=DataType.REGISTERS)]))
        self._ids = {d.id for d in devices}
        hooks: dict[str, Any] = {"trace_pdu": self._trace_pdu, "trace_packet": self._trace_packet}
        if self.config.tcp is not None:
            self._server = ModbusTcpServer(devices, address=self._tcp, **hooks)
        else:
            self._server = ModbusSerialServer(devices, framer=FramerType.RTU, port=port_path,
                                              baudrate=self.config.baud, parity=self.config.parity, **hooks)
        await self._server.serve_forever(background=True)
        ticker = asyncio.create_task(self._ticker())
        self._ready.set()
        await self._stop_event.wait()
        ticker.cancel()
        await self._server.shutdown()

    async def _ticker(self) -> None:
        last = time.monotonic()
        while True:
            await asyncio.sleep(self.config.tick)
            now = time.monotonic()
            dt = (now - last) * self.config.time_scale
            last = now
            if self.faults.frozen:
                continue
            with self.lock:
                self.cutter.tick(dt)
                if self.vfd is not None:
                    self.vfd.tick(dt)

    # --- pymodbus hooks -----------------------------------------------------------------------

    def _trace_pdu(self, sending: bool, pdu: ModbusPDU) -> ModbusPDU | None:
        if sending:
            return pdu
        if pdu.dev_id not in self._ids or time.monotonic() < self.faults.stall_until:
            self.faults.silenced += 1
            return None   # no answer: a foreign id on the bus, or a stalled controller
        return pdu

    def _trace_packet(self, sending: bool, data: bytes) -> bytes:
        f = self.faults
        if sending and f.corrupt_left > 0 and self.config.rtu is not None and len(data) >= 4:
            f.corrupt_left -= 1
            return data[:-1] + bytes([data[-1] ^ 0xA5])
        return data

    async def _cutter_action(self, function_code: int, start_address: int, address: int, count: int,
                             registers: list[int], set_values: list[int] | list[bool] | None) -> ExcCodes | None:
        f = self.faults
        if f.exceptions_left > 0:
            f.exceptions_left -= 1
            return ExcCodes(f.exception_code)
        if function_code in (1, 2, 5, 15):
            return ExcCodes(ILLEGAL_FUNCTION)
        with self.lock:
            if set_values is not None and function_code in (6, 16, 23):
                code = self.cutter.on_write(address, [int(v) for v in set_values])
                if code:
                    return ExcCodes(code)
                self._arm_faults()
            self.cutter.publish(registers, start_address)
        return None

    async def _vfd_action(self, function_code: int, start_address: int, address: int, count: int,
                          registers: list[int], set_values: list[int] | list[bool] | None) -> ExcCodes | None:
        assert self.vfd is not None
        with self.lock:
            if set_values is not None:
                code = self.vfd.on_write(function_code, address, list(set_values))
                if code:
                    return ExcCodes(code)
            self.vfd.publish(registers, start_address)
        if set_values is not None and function_code in (5, 15):
            # pymodbus stores the written bit after us; our coils are state, republish once it landed
            assert self._loop is not None
            self._loop.call_soon(self.vfd.publish, registers, start_address)
        return None

    def _arm_faults(self) -> None:
        f, n = self.faults, self.cutter.accepted
        if f.drop_after_blocks is not None and n >= f.drop_after_blocks:
            f.drop_after_blocks = None
            f.fired.append(f"drop@{n}")
            assert self._loop is not None
            self._loop.call_later(0.001, self.drop_connections)
        if f.stall_after_blocks is not None and n >= f.stall_after_blocks[0]:
            f.stall_until = time.monotonic() + f.stall_after_blocks[1]
            f.fired.append(f"stall@{n}")
            f.stall_after_blocks = None
        if f.exception_after_blocks is not None and n >= f.exception_after_blocks[0]:
            _, f.exception_code, f.exceptions_left = f.exception_after_blocks
            f.fired.append(f"exception@{n}")
            f.exception_after_blocks = None
        if f.freeze_after_blocks is not None and n >= f.freeze_after_blocks:
            f.frozen = True
            f.fired.append(f"freeze@{n}")
            f.freeze_after_blocks = None
        if f.corrupt_crc_after_blocks is not None and n >= f.corrupt_crc_after_blocks[0]:
            f.corrupt_left = f.corrupt_crc_after_blocks[1]
            f.fired.append(f"crc@{n}")
            f.corrupt_crc_after_blocks = None

    def drop_connections(self) -> int:
        """Close every open TCP connection now (call from any thread); how many were closed."""
        if self._loop is not None and threading.current_thread() is not self._thread:
            done = threading.Event()
            out: list[int] = []
            self._loop.call_soon_threadsafe(lambda: (out.append(self.drop_connections()), done.set()))
            done.wait(2.0)
            return out[0] if out else 0
        server = self._server
        conns = list(server.active_connections.values()) if server is not None else []
        for conn in conns:
            if conn.transport is not None:
                conn.transport.abort() if hasattr(conn.transport, "abort") else conn.transport.close()
        return len(conns)

    def _log_executed(self, record: dict) -> None:
        if self._log_file is not None:
            self._log_file.write(json.dumps(record) + "\n")
            self._log_file.flush()

    @property
    def executed(self) -> list[dict]:
        """Executed-block records so far (same keys as the JSONL log)."""
        with self.lock:
            return list(self.cutter.executed_records)
