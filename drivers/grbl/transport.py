"""Byte transports under the GRBL link: a serial port opened by path or pyserial URL, or an
injected handler (for unit tests, like httpx's MockTransport).

pyserial's exceptions are translated here, at the boundary: a vanished port or EIO becomes
:class:`LinkLost`, a write that cannot drain becomes :class:`DeviceTimeout`.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import Protocol

import serial

from cellctl.errors import DeviceError, DeviceTimeout, LinkLost


class Transport(Protocol):
    """What the link needs from a byte pipe."""

    name: str

    def read(self) -> bytes:
        """Bytes available now, waiting up to a short poll interval (~50 ms); ``b""`` when none."""

    def write(self, data: bytes) -> None:
        """Write all of ``data``; raises :class:`LinkLost` or :class:`DeviceTimeout`."""

    def close(self) -> None: ...


class SerialTransport:
    """A pyserial port: ``/dev/ttyUSB0``, a pty path, ``socket://host:port``, ``rfc2217://host:port``."""

    def __init__(self, url: str, baud: int = 115200, poll_s: float = 0.05, write_timeout_s: float = 10.0) -> None:
        self.name = url
        try:
            wt = None if url.lower().startswith("rfc2217://") else write_timeout_s  # pyserial: rfc2217 has no write_timeout
            self._ser = serial.serial_for_url(url, baudrate=baud, timeout=poll_s, write_timeout=wt)
        except (serial.SerialException, OSError, ValueError, NotImplementedError) as err:
            raise DeviceError(f"{url}: cannot open port: {err}") from err
        self._closed = False

    def read(self) -> bytes:
        try:
            data = self._ser.read(1)
            if data:
                waiting = self._ser.in_waiting
                if waiting:
                    data += self._ser.read(waiting)
            return data
        except (serial.SerialException, OSError, TypeError, AttributeError) as err:
            if self._closed:
                return b""
            raise LinkLost(f"{self.name}: link lost while reading: {err}") from err

    def write(self, data: bytes) -> None:
        try:
            self._ser.write(data)
        except serial.SerialTimeoutException as err:
            raise DeviceTimeout(f"{self.name}: write timed out (controller not reading)") from err
        except (serial.SerialException, OSError, TypeError, AttributeError) as err:
            raise LinkLost(f"{self.name}: link lost while writing: {err}") from err

    def close(self) -> None:
        self._closed = True
        try:
            self._ser.close()
        except (serial.SerialException, OSError):
            pass


class HandlerTransport:
    """An in-memory transport for unit tests: ``handler(bytes_written) -> bytes_to_read``.

    :meth:`push` injects unsolicited bytes (alarms, banners); :meth:`lose` makes the next read
    raise :class:`LinkLost`, as a vanished port would.
    """

    def __init__(self, handler: Callable[[bytes], bytes], name: str = "handler://", poll_s: float = 0.01) -> None:
        self.name = name
        self._handler = handler
        self._out: queue.Queue[bytes] = queue.Queue()
        self._lost = threading.Event()
        self._poll = poll_s
        self.written = bytearray()

    def push(self, data: bytes) -> None:
        self._out.put(data)

    def lose(self) -> None:
        self._lost.set()

    def read(self) -> bytes:
        if self._lost.is_set():
            raise LinkLost(f"{self.name}: link lost while reading: device vanished")
        try:
            return self._out.get(timeout=self._poll)
        except queue.Empty:
            return b""

    def write(self, data: bytes) -> None:
        if self._lost.is_set():
            raise LinkLost(f"{self.name}: link lost while writing: device vanished")
        self.written += data
        reply = self._handler(data)
        if reply:
            self._out.put(reply)

    def close(self) -> None:
        pass


def open_transport(url: str, baud: int = 115200) -> SerialTransport:
    """Open a serial transport by device path or pyserial URL."""
    return SerialTransport(url, baud)


__all__ = ["Transport", "SerialTransport", "HandlerTransport", "open_transport"]
