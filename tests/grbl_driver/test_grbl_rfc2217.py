"""The GRBL link over ``rfc2217://127.0.0.1:PORT``: a real RFC 2217 (Telnet COM-port) server in a
thread, built on pyserial's own server side (:class:`serial.rfc2217.PortManager`, the loop of
pyserial's examples/rfc2217_server.py), bridging TCP to the GRBL simulator's pty.

Client side is the production stack unchanged: ``GrblMachine(url)`` -> ``GrblLink.open`` ->
``serial.serial_for_url``. Ground truth is the simulator's executed-block log and its own state.
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import serial
import serial.rfc2217

from cellctl.machine import JOB_ENDED, JOB_FINISHED, JOB_STOPPED, Job, MachineController
from cellctl.machine.grbl import GrblMachine
from drivers.grbl.program import clean_program
from simulators.grbl.report import BUILD, VERSION
from simulators.grbl.testing import running_simulator

#: fast axes so the simulated motion takes well under a second at the time scale used
FAST = {110: 6000.0, 111: 6000.0, 112: 6000.0, 120: 1000.0, 121: 1000.0, 122: 1000.0}

PROGRAM = ["G21G90G94", "G10L2P1X-50Y-50Z-5", "G0Z1", "G0X0Y0", "G1Z-1F3000",
           "G1X5Y0", "G1X5Y5", "G1X0Y5", "G1X0Y0", "G0Z1"]
#: the machine-space end (mm) of every motion line above: G54 = (-50, -50, -5)
EXPECTED = [(3, (0.0, 0.0, -4.0)), (4, (-50.0, -50.0, -4.0)), (5, (-50.0, -50.0, -6.0)),
            (6, (-45.0, -50.0, -6.0)), (7, (-45.0, -45.0, -6.0)), (8, (-50.0, -45.0, -6.0)),
            (9, (-50.0, -50.0, -6.0)), (10, (-50.0, -50.0, -4.0))]


class _PtyPort(serial.Serial):
    """The simulator's pty as the server's serial port. A pty has no modem lines (TIOCMGET/TIOCMBIS
    fail with ENOTTY), so it reports a wired null-modem cable: CTS, DSR and CD asserted, no ring,
    and DTR/RTS/break requests from the client are accepted and ignored."""

    @property
    def cts(self) -> bool:
        return True

    @property
    def dsr(self) -> bool:
        return True

    @property
    def ri(self) -> bool:
        return False

    @property
    def cd(self) -> bool:
        return True

    def _update_dtr_state(self) -> None:
        pass

    def _update_rts_state(self) -> None:
        pass

    def _update_break_state(self) -> None:
        pass


class Rfc2217Server:
    """One RFC 2217 server on 127.0.0.1 (ephemeral port) for ``pty_path``, one client at a time."""

    def __init__(self, pty_path: str) -> None:
        self.pty_path = pty_path
        self._listener = socket.create_server(("127.0.0.1", 0))
        self._listener.settimeout(0.1)
        self.port: int = self._listener.getsockname()[1]
        self.url = f"rfc2217://127.0.0.1:{self.port}"
        self._stop = threading.Event()
        self.connections = 0
        self.error: BaseException | None = None
        self.to_serial = 0       # data bytes delivered to the pty (after Telnet/RFC 2217 filtering)
        self.to_network = 0      # data bytes read from the pty (before IAC escaping)
        self._thread = threading.Thread(target=self._serve, name="rfc2217-server", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._listener.close()
        assert not self._thread.is_alive(), "rfc2217 server thread did not stop"
        if self.error is not None:
            raise RuntimeError(f"rfc2217 server failed: {self.error!r}") from self.error

    def _serve(self) -> None:
        try:
            while not self._stop.is_set():
                try:
                    conn, _ = self._listener.accept()
                except TimeoutError:
                    continue
                self.connections += 1
                with conn:
                    self._bridge(conn)
        except BaseException as err:  # surfaced by stop()
            self.error = err

    def _bridge(self, conn: socket.socket) -> None:
        """pyserial's examples/rfc2217_server.py Redirector: pty -> escape -> socket; socket -> filter -> pty."""
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.settimeout(0.1)
        ser = _PtyPort(self.pty_path, 115200, timeout=0.05)
        wlock = threading.Lock()
        alive = threading.Event()
        alive.set()

        class _Net:
            @staticmethod
            def write(data: bytes) -> None:
                with wlock:
                    conn.sendall(data)

        manager = serial.rfc2217.PortManager(ser, _Net())

        def pty_to_net() -> None:
            while alive.is_set() and not self._stop.is_set():
                try:
                    data = ser.read(ser.in_waiting or 1)
                    if data:
                        self.to_network += len(data)
                        _Net.write(b"".join(manager.escape(data)))
                except (OSError, serial.SerialException):
                    break
            alive.clear()

        reader = threading.Thread(target=pty_to_net, name="rfc2217-pty-reader", daemon=True)
        reader.start()
        try:
            while alive.is_set() and not self._stop.is_set():
                try:
                    data = conn.recv(1024)
                except TimeoutError:
                    manager.check_modem_lines()
                    continue
                except OSError:
                    break
                if not data:
                    break                      # the client closed the connection
                out = b"".join(manager.filter(data))
                if out:
                    self.to_serial += len(out)
                    ser.write(out)
        finally:
            alive.clear()
            reader.join(timeout=2.0)
            ser.close()


@contextlib.contextmanager
def rfc2217_bridge(pty_path: str) -> Iterator[Rfc2217Server]:
    server = Rfc2217Server(pty_path)
    server.start()
    try:
        yield server
    finally:
        server.stop()


@contextlib.contextmanager
def controller(url: str) -> Iterator[tuple[MachineController, GrblMachine]]:
    machine = GrblMachine(url, status_timeout=5.0)
    ctl = MachineController(machine)
    ctl.open()
    try:
        yield ctl, machine
    finally:
        ctl.close()


def _ends(records: list[dict]) -> list[tuple[int, tuple[float, ...]]]:
    return [(r["line"], tuple(round(v, 3) for v in r["end"])) for r in records if r["mode"] != "G4"]


def test_rfc2217_url_connects_reads_version_and_streams_exactly(tmp_path: Path) -> None:
    with running_simulator(time_scale=20.0, settings=FAST, executed_log=str(tmp_path / "exec.jsonl")) as sim:
        with rfc2217_bridge(sim.path) as server:
            with controller(server.url) as (ctl, machine):
                assert machine.link is not None and machine.link.name == server.url
                assert type(machine.link.transport._ser) is serial.rfc2217.Serial   # really the RFC 2217 client
                assert ctl.snapshot().state == "Idle"
                ctl.submit(machine.read_info).result(10)
                assert machine.version == f"{VERSION}.{BUILD}"     # [VER:1.1h.20190830:] from $I, through the bridge
                assert machine.settings[110] == FAST[110]          # $$ answered by the simulator
                before = sim.snapshot()["lines_received"]          # $I and $$ count too
                job = Job(lines=clean_program(PROGRAM), total=len(PROGRAM))
                ctl.start(job).result(10)
                snap = ctl.wait(lambda s: s.job in JOB_ENDED, 30)
                assert snap.job == JOB_FINISHED, snap.message
                assert snap.errors == () and snap.lines_acked == len(PROGRAM)
            assert server.connections == 1
            assert server.to_serial > sum(len(t) + 1 for t in PROGRAM)    # the program went through the bridge
        # every motion line ran once, in order, to its end point (the simulator numbers lines as received;
        # before the program the controller may ask `$#`, and `$G` when no status report has carried the
        # WCO yet, so the program starts 0-2 lines after `before`)
        ends = _ends(sim.executed)
        start = ends[0][0] - EXPECTED[0][0] if ends else before
        assert 0 <= start - before <= 2, (before, start)
        assert ends == [(start + n, end) for n, end in EXPECTED]
        assert sim.snapshot()["lines_received"] == start + len(PROGRAM)
        assert sim.snapshot()["rx_dropped"] == 0


def test_feed_hold_through_rfc2217_reaches_the_simulator(tmp_path: Path) -> None:
    prog = ["G21G90G94", "G1X-150F600"]       # 15 s of motion at 600 mm/min, 3 s at time scale 5
    with running_simulator(time_scale=5.0, settings=FAST, executed_log=str(tmp_path / "exec.jsonl")) as sim:
        with rfc2217_bridge(sim.path) as server:
            with controller(server.url) as (ctl, _machine):
                ctl.start(Job(lines=clean_program(prog), total=len(prog))).result(10)
                ctl.wait(lambda s: s.state == "Run", 10)
                ctl.hold().result(5)
                deadline = time.monotonic() + 10.0
                while not str(sim.snapshot()["state"]).startswith("Hold") and time.monotonic() < deadline:
                    time.sleep(0.02)
                assert str(sim.snapshot()["state"]).startswith("Hold")      # the simulator itself is held
                held = ctl.wait(lambda s: s.state == "Hold:0", 10)
                assert held.mpos is not None and -150.0 < held.mpos[0] < 0.0
                time.sleep(0.5)
                assert sim.snapshot()["state"] == "Hold:0"
                assert sim.executed == []                        # the move did not complete while held
                ctl.stop().result(5)
                snap = ctl.wait(lambda s: s.job == JOB_STOPPED, 10)
                assert snap.job == JOB_STOPPED
