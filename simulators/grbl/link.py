"""The simulator's end of the serial wire: a pseudo-terminal with optional baud pacing.

The simulator owns the pty master. It also keeps the slave open itself (in raw
mode, so no echo or line discipline mangles bytes), which is what lets a client
close and reopen the slave path without the master seeing a hang-up. Closing
the link (a fault, or ``stop()``) closes both, so a client gets EIO and the
``/dev/pts/N`` node disappears, like an unplugged USB adapter.

Pacing models an 8N1 UART: ``baud / 10`` bytes per second in each direction,
counted in *simulated* seconds (the wire speeds up with the time scale).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import select
import struct
import termios
import tty
from pathlib import Path

from cellctl.errors import ConfigError, DeviceError

#: seconds of wire time a paced direction may bank while bytes wait (rides over loop hiccups)
BANK = 0.02
#: bytes an idle direction may send at once: a short reply (``ok``) need not wait for the next
#: loop pass, but an idle line banks nothing more
IDLE_BYTES = 8.0


class PtyLink:
    """One pseudo-terminal; ``read()`` / ``write()`` never block."""

    def __init__(self, baud: int | None = None, symlink: str | os.PathLike[str] | None = None) -> None:
        if baud is not None and baud <= 0:
            raise ConfigError(f"baud rate must be positive, got {baud}")
        self.baud = baud
        try:
            self.master, self._slave = os.openpty()
        except OSError as err:
            raise DeviceError(f"cannot open a pseudo-terminal: {err.strerror}") from err
        tty.setraw(self._slave, termios.TCSANOW)
        attrs = termios.tcgetattr(self._slave)
        attrs[3] &= ~(termios.ECHO | termios.ECHONL | termios.ICANON | termios.ISIG | termios.IEXTEN)
        termios.tcsetattr(self._slave, termios.TCSANOW, attrs)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self._slave)
        self.symlink: Path | None = None
        if symlink is not None:
            self._make_symlink(Path(symlink))
        self._tx = bytearray()
        self._rx_credit = 0.0   # bytes the wire may still deliver (paced mode)
        self._tx_credit = 0.0
        self.closed = False
        self.bytes_in = 0
        self.bytes_out = 0

    def _make_symlink(self, link: Path) -> None:
        if link.is_symlink() or link.exists():
            if not link.is_symlink():
                raise ConfigError(f"--link {link}: exists and is not a symlink; refusing to replace it")
            link.unlink()
        try:
            link.symlink_to(self.path)
        except OSError as err:
            raise ConfigError(f"--link {link}: cannot create symlink: {err.strerror}") from err
        self.symlink = link

    # -- pacing -------------------------------------------------------------------------------
    def tick(self, dt: float) -> None:
        """Let ``dt`` simulated seconds of wire time pass (adds byte credit when paced).

        An idle line banks no time: credit only builds up while bytes are waiting in that
        direction (up to BANK seconds' worth, so a briefly delayed loop does not lose wire time).
        """
        if self.baud is None:
            return
        rate = self.baud / 10.0
        busy_cap = max(IDLE_BYTES, rate * BANK)
        rx_cap = busy_cap if self._fionread(self.master) > 0 else IDLE_BYTES
        tx_cap = busy_cap if self._tx else IDLE_BYTES
        self._rx_credit = min(self._rx_credit + rate * dt, rx_cap)
        self._tx_credit = min(self._tx_credit + rate * dt, tx_cap)

    @staticmethod
    def _fionread(fd: int) -> int:
        try:
            raw = fcntl.ioctl(fd, termios.FIONREAD, b"\0\0\0\0")
        except OSError:
            return 0
        return int(struct.unpack("i", raw)[0])

    def wait_readable(self, timeout: float) -> bool:
        """Block up to ``timeout`` wall seconds for input (or a pending write); True if input."""
        if self.closed:
            return False
        try:
            r, _, _ = select.select([self.master], [], [], timeout)
        except (OSError, ValueError):
            return False
        return bool(r)

    def read(self, limit: int = 4096) -> bytes:
        """Bytes the client wrote, at most what the wire allows now; b'' if none."""
        if self.closed:
            return b""
        n = limit
        if self.baud is not None:
            n = min(n, int(self._rx_credit))
            if n <= 0:
                return b""
        try:
            data = os.read(self.master, n)
        except BlockingIOError:
            return b""
        except OSError as err:
            if err.errno == errno.EIO:  # no client has the slave open (cannot happen while we hold it)
                return b""
            raise
        if self.baud is not None:
            self._rx_credit -= len(data)
        self.bytes_in += len(data)
        return data

    def write(self, data: bytes, unpaced: bool = False) -> None:
        """Queue bytes for the client; ``flush()`` sends what the wire allows.

        ``unpaced`` sends at once (the power-up banner, written before any client can listen).
        """
        if not self.closed:
            self._tx += data
            if unpaced:
                self._tx_credit += len(data)
            self.flush()

    def flush(self) -> None:
        """Send queued bytes (paced); keeps whatever the pty cannot take yet."""
        if self.closed or not self._tx:
            return
        n = len(self._tx)
        if self.baud is not None:
            n = min(n, int(self._tx_credit))
            if n <= 0:
                return
        try:
            sent = os.write(self.master, bytes(self._tx[:n]))
        except BlockingIOError:
            return
        except OSError as err:
            if err.errno in (errno.EIO, errno.EAGAIN):
                return
            raise
        del self._tx[:sent]
        if self.baud is not None:
            self._tx_credit -= sent
        self.bytes_out += sent

    @property
    def pending_output(self) -> int:
        return len(self._tx)

    def unread_by_client(self) -> int:
        """Bytes written to the pty that the client has not read yet (FIONREAD on the slave)."""
        if self.closed:
            return 0
        return self._fionread(self._slave)

    def close(self) -> None:
        """Close master and slave: the client sees EIO, the pts node and the symlink go away."""
        if self.closed:
            return
        self.closed = True
        for fd in (self.master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        if self.symlink is not None:
            with contextlib.suppress(OSError):
                if self.symlink.is_symlink():
                    self.symlink.unlink()
