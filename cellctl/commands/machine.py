"""``cellctl machine ACTION --port PORT``: status, unlock, home, reset, jog and zero a GRBL machine.

Each action opens the port, does one thing through the :class:`MachineController` (the same
code path the streamer and the terminal UI use) and reports in one line.
"""

from __future__ import annotations

import argparse
import sys
import threading

from cellctl.errors import ConfigError, ControllerAlarm, DeviceTimeout, GcodeError
from cellctl.machine import MachineController
from cellctl.machine.grbl import GrblMachine, alarm_text, error_text
from cellctl.profile import load_profile
from drivers.grbl.responses import Kind, Response


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("machine", help="status, unlock, home, reset, jog or zero a GRBL machine")
    p.add_argument("action", choices=["status", "unlock", "home", "reset", "jog", "zero"])
    p.add_argument("--port", help="device path, pty path or pyserial URL (default: the machine profile's)")
    p.add_argument("--baud", type=int)
    p.add_argument("--machine", help="machine profile TOML")
    p.add_argument("-x", type=float, default=0.0, help="jog: X distance, mm")
    p.add_argument("-y", type=float, default=0.0, help="jog: Y distance, mm")
    p.add_argument("-z", type=float, default=0.0, help="jog: Z distance, mm")
    p.add_argument("--feed", type=float, default=500.0, help="jog feed, mm/min")
    p.add_argument("--axes", default="XYZ", help="zero: axes whose G54 work zero is set here (default XYZ)")
    p.add_argument("--timeout", type=float, default=120.0, help="s to wait for the controller (homing is slow)")
    p.set_defaults(func=run)


def _command(ctl: MachineController, machine: GrblMachine, text: str, timeout: float) -> Response:
    """Send-response through the controller thread; wait for the answer."""
    done = threading.Event()
    box: list[Response] = []

    def answered(r: Response) -> None:
        box.append(r)
        done.set()
    ctl.submit(lambda: machine.command(text, answered)).result(10)
    if not done.wait(timeout):
        raise DeviceTimeout(f"{machine.url}: no answer to {text!r} within {timeout:g} s")
    r = box[0]
    if r.kind is Kind.ERROR:
        raise GcodeError(f"{machine.url}: {text!r} refused: error:{r.code} {error_text(r.code)}"
                         if r.code is not None else f"{machine.url}: {text!r} failed: {r.text}", code=r.code)
    return r


def run(args: argparse.Namespace) -> int:
    profile = load_profile(args.machine)
    port = args.port or profile.port
    machine = GrblMachine(port, args.baud or profile.baud, rx_size=profile.rx_buffer)
    ctl = MachineController(machine)
    ctl.open()
    try:
        if args.action == "status":
            s = ctl.wait(lambda s: s.state != "Unknown", 10)
            ctl.submit(machine.read_info).result(30) if not s.state.startswith(("Run", "Hold", "Jog", "Home")) \
                else None
            fmt = (lambda v: "-" if v is None else ",".join(f"{c:.3f}" for c in v))
            print(f"{port}: Grbl {machine.version or '?'}  {s.state}  MPos {fmt(s.mpos)}  WPos {fmt(s.wpos)}  "
                  f"Ov {s.overrides[0]}/{s.overrides[1]}/{s.overrides[2]} %")
            if machine.settings:
                st = machine.settings
                print(f"  travel X{st.get(130, 0):g} Y{st.get(131, 0):g} Z{st.get(132, 0):g} mm, max rate "
                      f"{st.get(110, 0):g}/{st.get(111, 0):g}/{st.get(112, 0):g} mm/min, accel "
                      f"{st.get(120, 0):g}/{st.get(121, 0):g}/{st.get(122, 0):g} mm/s^2")
            if s.state.startswith("Alarm"):
                print("  in Alarm: `cellctl machine home` or `cellctl machine unlock`", file=sys.stderr)
            return 0
        if args.action == "reset":
            ctl.reset().result(10)
            ctl.wait(lambda s: not machine.reset_pending, 10)
            print(f"{port}: soft reset; state {ctl.snapshot().state}")
            return 0
        if args.action == "unlock":
            _command(ctl, machine, "$X", args.timeout)
        elif args.action == "home":
            _command(ctl, machine, "$H", args.timeout)
        elif args.action == "jog":
            if not (args.x or args.y or args.z):
                raise ConfigError("jog: give a distance with -x, -y or -z (mm)")
            words = "".join(f"{a}{v:.3f}" for a, v in zip("XYZ", (args.x, args.y, args.z)) if v)
            if args.feed <= 0:
                raise ConfigError(f"jog: --feed must be positive (mm/min), got {args.feed}")
            _command(ctl, machine, f"$J=G91G21{words}F{args.feed:.0f}", args.timeout)
            ctl.wait(lambda s: s.state.startswith("Idle") or s.state.startswith("Alarm"), args.timeout)
        elif args.action == "zero":
            axes = args.axes.upper()
            if not axes or any(a not in "XYZ" for a in axes):
                raise ConfigError(f"zero: --axes must be letters of XYZ, got {args.axes!r}")
            _command(ctl, machine, "G10L20P1" + "".join(f"{a}0" for a in axes), args.timeout)
        snap = ctl.wait(lambda s: True, 1)
        if snap.last_alarm is not None and snap.state.startswith("Alarm"):
            raise ControllerAlarm(f"ALARM:{snap.last_alarm.code} {alarm_text(snap.last_alarm.code)}",
                                  code=snap.last_alarm.code)
        fmt = (lambda v: "-" if v is None else ",".join(f"{c:.3f}" for c in v))
        print(f"{port}: {args.action} ok; state {snap.state}, MPos {fmt(snap.mpos)}")
        return 0
    finally:
        ctl.close()


__all__ = ["register", "run"]
