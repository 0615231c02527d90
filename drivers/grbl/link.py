"""The GRBL link: a transport, a reader thread that turns bytes into :class:`Response` lines,
and a writer on which real-time bytes go out at once (a line is one write, never split, and a
real-time byte never waits in a queue behind lines).

The synchronous helpers (:meth:`command`, :meth:`soft_reset`, :meth:`settings`, ...) are for
the handshake and for send-response commands while nothing is streaming; the streamer reads
:meth:`get` directly. Only one thread consumes responses.
"""

from __future__ import annotations

import logging
import queue
import threading
import time

from cellctl.errors import ControllerAlarm, DeviceError, DeviceTimeout, GcodeError, LinkLost
from drivers.grbl.responses import RT, Kind, Response, parse_response
from drivers.grbl.status import StatusReport, StatusTracker, parse_status
from drivers.grbl.transport import Transport, open_transport

log = logging.getLogger("cellctl.grbl.link")

Vec3 = tuple[float, float, float]

#: a marker in the response queue that only wakes the consumer
_WAKE = Response(Kind.OTHER, "")


class GrblLink:
    """Bytes to and from one Grbl 1.1 controller."""

    def __init__(self, transport: Transport) -> None:
        self.transport = transport
        self.name = transport.name
        self._wlock = threading.Lock()
        self._q: queue.Queue[Response | None] = queue.Queue()
        self._stop = threading.Event()
        self.lost: LinkLost | None = None
        self.bytes_sent = 0
        self.tracker = StatusTracker()
        self._reader = threading.Thread(target=self._read_loop, name=f"grbl-reader {self.name}", daemon=True)
        self._reader.start()

    @classmethod
    def open(cls, url: str, baud: int = 115200) -> GrblLink:
        """Open ``url`` (device path, pty path, ``socket://``, ``rfc2217://``)."""
        return cls(open_transport(url, baud))

    # ---------------------------------------------------------------- reading
    def _read_loop(self) -> None:
        buf = b""
        while not self._stop.is_set():
            try:
                data = self.transport.read()
            except LinkLost as err:
                self.lost = err
                self._q.put(None)
                return
            except DeviceError as err:
                self.lost = LinkLost(str(err))
                self._q.put(None)
                return
            if not data:
                continue
            buf += data
            while b"\n" in buf:
                raw, buf = buf.split(b"\n", 1)
                text = raw.decode("ascii", errors="replace").strip("\r\x00 ")
                if text:
                    log.debug("< %s", text)
                    self._q.put(parse_response(text))

    def get(self, timeout: float, wakeable: bool = False) -> Response | None:
        """The next response, or ``None`` after ``timeout`` s (or at once on :meth:`wake` when
        ``wakeable``). Raises :class:`LinkLost` once the link is gone."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            try:
                item = self._q.get(timeout=left) if left > 0 else self._q.get_nowait()
            except queue.Empty:
                return None
            if item is None:
                self._q.put(None)
                assert self.lost is not None
                raise self.lost
            if item is _WAKE:
                if wakeable:
                    return None
                continue
            return item

    def wake(self) -> None:
        """Make a waiting :meth:`get` return now (an operator intent is queued)."""
        self._q.put(_WAKE)

    def drain(self) -> list[Response]:
        """Everything received so far, without waiting."""
        out: list[Response] = []
        while True:
            r = self.get(0)
            if r is None:
                return out
            out.append(r)

    # ---------------------------------------------------------------- writing
    def _write(self, data: bytes) -> None:
        if self.lost is not None:
            raise self.lost
        with self._wlock:
            try:
                self.transport.write(data)
            except LinkLost as err:
                self.lost = err
                raise
        self.bytes_sent += len(data)

    def send_line(self, text: str) -> int:
        """Send one cleaned line plus newline as a single write; returns the bytes sent."""
        data = text.encode("ascii") + b"\n"
        log.debug("> %s", text)
        self._write(data)
        return len(data)

    def send_lines(self, texts: list[str]) -> int:
        """Send several cleaned lines as one write (the caller keeps them within the RX window)."""
        data = "".join(t + "\n" for t in texts).encode("ascii")
        if log.isEnabledFor(logging.DEBUG):
            for t in texts:
                log.debug("> %s", t)
        self._write(data)
        return len(data)

    def send_realtime(self, byte: bytes) -> None:
        """Send a real-time command byte (``?``, ``!``, ``~``, 0x18, overrides...) immediately."""
        self._write(byte)

    def close(self) -> None:
        self._stop.set()
        self.transport.close()
        self._reader.join(timeout=1.0)

    # ------------------------------------------------------- synchronous helpers
    def command(self, text: str, timeout: float = 5.0) -> list[Response]:
        """Send-response: send ``text`` and collect every line up to its ``ok``.

        Raises :class:`GcodeError` for ``error:N``, :class:`ControllerAlarm` for an alarm,
        :class:`DeviceTimeout` when no ``ok`` comes within ``timeout`` s.
        """
        self.send_line(text)
        out: list[Response] = []
        deadline = time.monotonic() + timeout
        while True:
            r = self.get(max(0.0, deadline - time.monotonic()))
            if r is None:
                raise DeviceTimeout(f"{self.name}: no answer to {text!r} within {timeout:g} s")
            if r.kind is Kind.OK:
                return out
            if r.kind is Kind.ERROR:
                raise GcodeError(f"{self.name}: controller rejected {text!r} with error:{r.code}", code=r.code)
            if r.kind is Kind.ALARM:
                raise ControllerAlarm(f"{self.name}: ALARM:{r.code} while running {text!r}", code=r.code)
            if r.kind is Kind.STATUS:
                self.tracker.update(parse_status(r.text))
                continue
            out.append(r)

    def wait_for(self, kinds: set[Kind], timeout: float) -> Response | None:
        """Wait up to ``timeout`` s for a response of one of ``kinds``, dropping others (status is tracked)."""
        deadline = time.monotonic() + timeout
        while True:
            r = self.get(max(0.0, deadline - time.monotonic()))
            if r is None:
                return None
            if r.kind is Kind.STATUS:
                rep = self.tracker.update(parse_status(r.text))
                if Kind.STATUS in kinds:
                    return Response(Kind.STATUS, rep.raw, text=r.text)
                continue
            if r.kind in kinds:
                return r

    def soft_reset(self, timeout: float = 5.0) -> str:
        """Send Ctrl-X and wait for the banner; returns its version (e.g. ``"1.1h"``)."""
        self.drain()
        self.send_realtime(RT.RESET)
        r = self.wait_for({Kind.BANNER}, timeout)
        if r is None:
            raise DeviceTimeout(f"{self.name}: no Grbl banner within {timeout:g} s after a soft reset")
        self.tracker.reset()
        return r.text

    def query_status(self, timeout: float = 2.0, every: float = 0.5) -> StatusReport:
        """Send ``?`` (again every ``every`` s: one sent while the board boots is lost) and return
        the completed status report."""
        deadline = time.monotonic() + timeout
        while True:
            self.send_realtime(RT.STATUS)
            left = deadline - time.monotonic()
            r = self.wait_for({Kind.STATUS}, max(0.0, min(every, left)))
            if r is not None:
                assert self.tracker.last is not None
                return self.tracker.last
            if time.monotonic() >= deadline:
                raise DeviceTimeout(f"{self.name}: no status report within {timeout:g} s")

    def settings(self, timeout: float = 5.0) -> dict[int, float]:
        """``$$``: the controller's settings, number -> value."""
        out: dict[int, float] = {}
        for r in self.command("$$", timeout):
            if r.kind is Kind.SETTING and r.name[1:].isdigit():
                try:
                    out[int(r.name[1:])] = float(r.text)
                except ValueError:
                    continue
        return out

    def build_info(self, timeout: float = 5.0) -> tuple[str, str]:
        """``$I``: the ``[VER:...]`` and ``[OPT:...]`` payloads."""
        ver = opt = ""
        for r in self.command("$I", timeout):
            if r.kind is Kind.VER:
                ver = r.text
            elif r.kind is Kind.OPT:
                opt = r.text
        return ver, opt

    def offsets(self, timeout: float = 5.0) -> dict[str, Vec3]:
        """``$#``: work offsets G54..G59, G28, G30, G92 (mm)."""
        out: dict[str, Vec3] = {}
        for r in self.command("$#", timeout):
            if r.kind is Kind.PARAM and r.name not in ("TLO", "PRB"):
                try:
                    x, y, z = (float(v) for v in r.text.split(",")[:3])
                except ValueError:
                    continue
                out[r.name] = (x, y, z)
        return out

    def parser_state(self, timeout: float = 5.0) -> str:
        """``$G``: the ``[GC:...]`` payload."""
        for r in self.command("$G", timeout):
            if r.kind is Kind.GC:
                return r.text
        return ""


__all__ = ["GrblLink"]
