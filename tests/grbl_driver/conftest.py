"""Unit-test helpers for the GRBL driver: a scripted controller behind a HandlerTransport.

This is a deliberately small fake for protocol-level unit tests (ordering, window accounting,
error/alarm handling); behaviour against a full Grbl model is tested in tests/grbl_stream over
real ptys with the simulator.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import pytest

from drivers.grbl.link import GrblLink
from drivers.grbl.transport import HandlerTransport


class ScriptedGrbl:
    """Answers ``?`` with a status, each complete line with ``ok`` (or a scripted reply)."""

    def __init__(self) -> None:
        self.state = "Idle"
        self.pos = (0.0, 0.0, 0.0)
        self.lines: list[str] = []
        self.realtime: list[bytes] = []
        self.replies: dict[str, bytes] = {"$$": b"$110=500.000\r\n$130=200.000\r\nok\r\n",
                                          "$I": b"[VER:1.1h.20190830:]\r\n[OPT:V,15,128]\r\nok\r\n",
                                          "$#": b"[G54:-200.000,-200.000,-10.000]\r\n[G92:0.000,0.000,0.000]\r\n"
                                                b"[TLO:0.000]\r\n[PRB:0.000,0.000,0.000:0]\r\nok\r\n"}
        self.hook: Callable[[str], bytes | None] | None = None
        self.hold_acks = False
        self._held: list[str] = []
        self._buf = b""
        self.lock = threading.Lock()

    def status(self) -> bytes:
        x, y, z = self.pos
        return f"<{self.state}|MPos:{x:.3f},{y:.3f},{z:.3f}|FS:0,0>\r\n".encode()

    def __call__(self, data: bytes) -> bytes:
        out = b""
        with self.lock:
            for b in data:
                c = bytes([b])
                if c == b"?":
                    out += self.status()
                elif c in (b"!", b"~", b"\x18", b"\x85") or b >= 0x80:
                    self.realtime.append(c)
                    if c == b"!":
                        self.state = "Hold:0"
                    elif c == b"~":
                        self.state = "Idle"
                    elif c == b"\x18":
                        self.state = "Idle"
                        out += b"\r\nGrbl 1.1h ['$' for help]\r\n"
                elif c == b"\n":
                    line = self._buf.decode()
                    self._buf = b""
                    self.lines.append(line)
                    reply = self.hook(line) if self.hook else None
                    if reply is None:
                        reply = self.replies.get(line, b"ok\r\n")
                    if self.hold_acks:
                        self._held.append(reply.decode())
                    else:
                        out += reply
                else:
                    self._buf += c
        return out

    def release(self) -> bytes:
        with self.lock:
            out = "".join(self._held).encode()
            self._held.clear()
            return out


@pytest.fixture
def scripted() -> tuple[ScriptedGrbl, HandlerTransport, GrblLink]:
    grbl = ScriptedGrbl()
    transport = HandlerTransport(grbl)
    link = GrblLink(transport)
    yield grbl, transport, link
    link.close()
