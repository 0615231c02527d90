"""A Modbus master link (pymodbus sync client) with errors translated, retries and reconnection.

Requests that get no answer (timeout, bad CRC) or hit a dropped connection are retried with
exponential backoff for up to ``retry_for`` s, reconnecting as needed; an exception response that
says "busy" (code 6) is retried too, any other exception response is raised as
:class:`ModbusExceptionResponse`. Times in s.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from pymodbus.client import ModbusSerialClient, ModbusTcpClient
from pymodbus.exceptions import ConnectionException, ModbusException, ModbusIOException

from cellctl.errors import DeviceError, DeviceTimeout, LinkLost
from drivers.modbus.url import LinkSpec, parse_link_url

log = logging.getLogger("cellctl.modbus")
logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
T = TypeVar("T")
TRANSIENT = {4, 5, 6, 10, 11}   # device failure, acknowledge, busy, gateway: worth asking again
EXCEPTION_NAMES = {1: "illegal function", 2: "illegal data address", 3: "illegal data value",
                   4: "device failure", 5: "acknowledge", 6: "device busy", 8: "memory parity error",
                   10: "gateway path unavailable", 11: "gateway target failed to respond"}


class _RtuClient(ModbusSerialClient):
    """pymodbus's serial client, reading a reply by the length its header gives (blocking reads that
    return when the bytes are there) instead of polling until 1 ms passes without a new byte: that
    saves 1-2 ms a transaction, 5-10 % of the line at 115200 baud."""

    def recv(self, size: int | None) -> bytes:
        sock = self.socket
        if size is not None or sock is None:
            return super().recv(size)
        try:
            head = sock.read(3)              # device id, function code, byte count / address high
            if len(head) < 3:
                return head
            fc = head[1]
            if fc & 0x80:
                need = 5                     # exception: id fc code crc crc
            elif fc in (1, 2, 3, 4, 23):
                need = 5 + head[2]
            elif fc in (5, 6, 15, 16):
                need = 8
            else:
                return head + super().recv(None)
            return head + sock.read(need - 3)
        except OSError as err:
            self.close()
            raise ConnectionException(str(self)) from err


class ModbusExceptionResponse(DeviceError):
    """The device answered a request with a Modbus exception code."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code


@dataclass
class LinkCounters:
    """What the link had to do: requests, retries after no answer, reconnects, busy answers."""

    requests: int = 0
    timeouts: int = 0
    lost: int = 0
    reconnects: int = 0
    busy: int = 0
    exceptions: int = 0


class ModbusLink:
    """One Modbus master. ``device_id`` for every request unless a call names another."""

    def __init__(self, spec: LinkSpec | str, device_id: int = 1, retry_for: float = 10.0,
                 backoff: tuple[float, float] = (0.02, 1.0)) -> None:
        self.spec = parse_link_url(spec) if isinstance(spec, str) else spec
        self.device_id = self.spec.device_id or device_id
        self.retry_for = retry_for
        self.backoff = backoff
        self.counters = LinkCounters()
        self._client: ModbusTcpClient | ModbusSerialClient | None = None

    def _make_client(self) -> ModbusTcpClient | ModbusSerialClient:
        s = self.spec
        if s.kind == "tcp":
            return ModbusTcpClient(s.host, port=s.port, timeout=s.timeout, retries=0, reconnect_delay=0.0)
        return _RtuClient(s.path, baudrate=s.baud, parity=s.parity, timeout=s.timeout, retries=0,
                          reconnect_delay=0.0)

    def connect(self) -> None:
        """Open the link; LinkLost when the port or host cannot be reached."""
        if self._client is None:
            self._client = self._make_client()
        try:
            ok = self._client.connect()
        except (OSError, ModbusException) as err:
            raise LinkLost(f"{self.spec}: cannot connect: {err}") from err
        if not ok:
            raise LinkLost(f"{self.spec}: cannot connect")

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None

    def __enter__(self) -> ModbusLink:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- one request, translated ---------------------------------------------------------------

    def _once(self, what: str, fn: Callable[[Any], Any]) -> Any:
        if self._client is None:
            self.connect()
        assert self._client is not None
        self.counters.requests += 1
        try:
            rsp = fn(self._client)
        except ModbusIOException as err:
            raise DeviceTimeout(f"{self.spec}: no answer to {what}") from err
        except (ConnectionException, OSError) as err:
            raise LinkLost(f"{self.spec}: link lost during {what}: {err}") from err
        except ModbusException as err:
            raise DeviceError(f"{self.spec}: {what}: {err}") from err
        if rsp.isError():
            code = int(getattr(rsp, "exception_code", 0))
            name = EXCEPTION_NAMES.get(code, "unknown")
            raise ModbusExceptionResponse(f"{self.spec}: {what}: exception {code} ({name})", code)
        return rsp

    def call(self, what: str, fn: Callable[[Any], T]) -> T:
        """Run one request with retries and reconnection for up to ``retry_for`` s."""
        deadline = time.monotonic() + self.retry_for
        delay = self.backoff[0]
        failures = 0
        while True:
            try:
                return self._once(what, fn)
            except ModbusExceptionResponse as err:
                self.counters.exceptions += 1
                if err.code not in TRANSIENT:
                    raise
                self.counters.busy += err.code == 6
                last: DeviceError = err
            except DeviceTimeout as err:
                self.counters.timeouts += 1
                last = err
            except LinkLost as err:
                self.counters.lost += 1
                last = err
                self.close()
            failures += 1
            if time.monotonic() + delay > deadline:
                raise last
            if not (failures == 1 and isinstance(last, LinkLost)):   # a dropped link: reconnect at once
                log.debug("%s; retrying in %.3f s", last, delay)
                time.sleep(delay)
                delay = min(delay * 2, self.backoff[1])
            if self._client is None:
                try:
                    self.connect()
                    self.counters.reconnects += 1
                except LinkLost as err:
                    last = err
                    if time.monotonic() + delay > deadline:
                        raise

    # --- the requests the driver needs ---------------------------------------------------------

    def read(self, address: int, count: int, function: int = 3, device_id: int | None = None) -> list[int]:
        """Read ``count`` registers (FC03 holding or FC04 input)."""
        dev = device_id or self.device_id
        if function == 4:
            rsp = self.call(f"read input registers {address}+{count}",
                            lambda c: c.read_input_registers(address, count=count, device_id=dev))
        else:
            rsp = self.call(f"read holding registers {address}+{count}",
                            lambda c: c.read_holding_registers(address, count=count, device_id=dev))
        return list(rsp.registers)

    def write(self, address: int, values: list[int], device_id: int | None = None) -> None:
        """Write registers: FC06 for one, FC16 for several."""
        dev = device_id or self.device_id
        if len(values) == 1:
            self.call(f"write register {address}",
                      lambda c: c.write_register(address, values[0], device_id=dev))
        else:
            self.call(f"write registers {address}+{len(values)}",
                      lambda c: c.write_registers(address, values, device_id=dev))

    def write_coil(self, address: int, value: bool, device_id: int | None = None) -> None:
        """Write one coil (FC05)."""
        dev = device_id or self.device_id
        self.call(f"write coil {address}", lambda c: c.write_coil(address, value, device_id=dev))
