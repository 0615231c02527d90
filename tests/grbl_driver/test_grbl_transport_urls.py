"""The link opens pyserial URLs, not only device paths: loop:// and socket:// on 127.0.0.1."""

from __future__ import annotations

import socket
import threading
import time

from drivers.grbl.link import GrblLink
from drivers.grbl.responses import Kind


def test_loop_url_echoes_through_the_link() -> None:
    link = GrblLink.open("loop://")
    try:
        link.send_line("ok")                  # loop:// echoes what is written
        r = link.wait_for({Kind.OK}, 2.0)
        assert r is not None and r.kind is Kind.OK
    finally:
        link.close()


def test_socket_url_to_a_tcp_controller() -> None:
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = server.getsockname()[1]

    def serve() -> None:
        conn, _ = server.accept()
        with conn:
            time.sleep(0.3)   # pyserial's socket:// open() flushes its input: a banner sent at once may be lost
            conn.sendall(b"\r\nGrbl 1.1h ['$' for help]\r\n")
            buf = b""
            while True:
                data = conn.recv(1024)
                if not data:
                    return
                for b in data:
                    if b == ord("?"):
                        conn.sendall(b"<Idle|MPos:1.000,2.000,3.000|FS:0,0>\r\n")
                    elif b == ord("\n"):
                        conn.sendall(b"[VER:1.1h.20190830:]\r\n[OPT:V,15,128]\r\nok\r\n" if buf == b"$I" else b"ok\r\n")
                        buf = b""
                    else:
                        buf += bytes([b])
    th = threading.Thread(target=serve, daemon=True)
    th.start()
    link = GrblLink.open(f"socket://127.0.0.1:{port}")
    try:
        banner = link.wait_for({Kind.BANNER}, 3.0)
        assert banner is not None and banner.text == "1.1h"
        assert link.query_status().mpos == (1.0, 2.0, 3.0)
        assert link.build_info()[0] == "1.1h.20190830:"
    finally:
        link.close()
        server.close()
