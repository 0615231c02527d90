"""A virtual RS-485 line: two pseudo-terminals joined by a relay that paces bytes at the baud rate.

The server opens one slave pty (:attr:`VirtualLine.server_path`), the master opens the other
(:attr:`VirtualLine.client_path`, optionally behind a symlink). Ptys do not enforce a baud rate, so
the relay delivers each chunk when its last character would have arrived on a real line:
``bits_per_char / baud`` s a character (10 bits for 8N1, 11 with parity). The line is half-duplex,
shared by both directions, and a frame starts no sooner than the Modbus inter-frame silence t3.5 after
the previous one ended (3.5 characters; fixed 1.75 ms above 19200 baud), as a compliant master and
slave would wait. Times in s.
"""

from __future__ import annotations

import errno
import os
import select
import threading
import time
import tty
from pathlib import Path

from cellctl.errors import DeviceError


class VirtualLine:
    """Two ptys and a pacing relay thread; ``baud=None`` relays without pacing."""

    def __init__(self, baud: int | None = 115200, parity: str = "N", link: str | Path | None = None,
                 chunk_s: float = 0.001) -> None:
        self.baud = baud
        self.char_time = (11 if parity.upper() != "N" else 10) / baud if baud else 0.0
        self.silence = (1.75e-3 if baud > 19200 else 3.5 * self.char_time) if baud else 0.0
        self._line_free = 0.0          # when the last character on the line ends
        self._line_dir = -1            # which direction sent it
        self._line_lock = threading.Lock()
        self.chunk_s = chunk_s
        self.link = Path(link) if link else None
        self._fds: list[int] = []
        self._threads: list[threading.Thread] = []
        self._running = False
        self.server_path = ""
        self.client_path = ""
        self.bytes_relayed = 0

    def start(self) -> str:
        """Create the ptys and start relaying; the path a master opens."""
        pairs = [os.openpty() for _ in range(2)]
        for master, slave in pairs:
            tty.setraw(slave)
            self._fds += [master, slave]
        (ma, sa), (mb, sb) = pairs
        self.server_path, self.client_path = os.ttyname(sa), os.ttyname(sb)
        if self.link is not None:
            if self.link.is_symlink() or self.link.exists():
                if not self.link.is_symlink():
                    raise DeviceError(f"{self.link}: exists and is not a symlink; will not replace it")
                self.link.unlink()
            self.link.symlink_to(self.client_path)
        self._running = True
        for k, (src, dst) in enumerate(((ma, mb), (mb, ma))):
            t = threading.Thread(target=self._pump, args=(src, dst, k), daemon=True, name="rtu-line")
            t.start()
            self._threads.append(t)
        return str(self.link) if self.link else self.client_path

    def _reserve(self, direction: int, n: int) -> float:
        """Book the line for ``n`` characters from ``direction``; when they start."""
        with self._line_lock:
            now = time.monotonic()
            if now < self._line_free and direction == self._line_dir:
                start = self._line_free                       # the same frame, still on the wire
            else:
                start = max(now, self._line_free + self.silence)
            self._line_free = start + n * self.char_time
            self._line_dir = direction
            return start

    def _pump(self, src: int, dst: int, direction: int) -> None:
        while self._running:
            try:
                ready, _, _ = select.select([src], [], [], 0.05)
            except (OSError, ValueError):
                return
            if not ready:
                continue
            try:
                data = os.read(src, 4096)
            except OSError as err:
                if err.errno in (errno.EIO, errno.EBADF):   # the other side closed its slave: wait
                    time.sleep(0.02)
                    continue
                raise
            if not data:
                continue
            if not self.char_time:
                self._write(dst, data)
                continue
            t = self._reserve(direction, len(data))
            per_chunk = max(1, int(self.chunk_s / self.char_time))
            for i in range(0, len(data), per_chunk):
                chunk = data[i:i + per_chunk]
                t += len(chunk) * self.char_time
                delay = t - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                self._write(dst, chunk)

    def _write(self, fd: int, data: bytes) -> None:
        try:
            os.write(fd, data)
            self.bytes_relayed += len(data)
        except OSError:
            pass   # nobody listening on that side: bytes on a dead line are lost

    def stop(self) -> None:
        """Stop relaying and close the ptys (removes the symlink)."""
        self._running = False
        for t in self._threads:
            t.join(timeout=1.0)
        for fd in self._fds:
            try:
                os.close(fd)
            except OSError:
                pass
        self._fds.clear()
        if self.link is not None and self.link.is_symlink():
            self.link.unlink()

    def __enter__(self) -> VirtualLine:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
