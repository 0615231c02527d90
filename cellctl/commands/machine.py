"""``cellctl machine ACTION``: status, unlock, home, reset, jog and zero a machine of either kind.

The machine comes from the profile (``--machine``) or ``--port`` (a GRBL port, or ``tcp://`` /
``rtu://`` for a Modbus cutter). Each action opens the link, does one thing through the
:class:`MachineController` (the code path the streamer and the terminal UI use) and reports in one
line. Actions wait for motion to end as real firmware needs (:mod:`cellctl.machine.actions`): a jog
returns once the machine is Idle again, with the final position.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from cellctl.errors import ConfigError
from cellctl.machine import MachineController, MachineSnapshot
from cellctl.machine import actions
from cellctl.machine.factory import open_backend
from cellctl.profile import MachineProfile, load_profile


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("machine", help="status, unlock, home, reset, jog or zero the machine (GRBL or Modbus)")
    p.add_argument("action", choices=["status", "unlock", "home", "reset", "jog", "zero"])
    p.add_argument("--port", help="GRBL device path, pty path or pyserial URL; tcp:// or rtu:// for a Modbus "
                                  "cutter (default: the machine profile's)")
    p.add_argument("--baud", type=int, help="serial baud rate (GRBL, Modbus RTU)")
    p.add_argument("--machine", help="machine profile TOML")
    p.add_argument("--profile", metavar="REGMAP.toml", help="Modbus register map (default: cellctl's default map)")
    p.add_argument("-x", type=float, default=0.0, help="jog: X distance, mm")
    p.add_argument("-y", type=float, default=0.0, help="jog: Y distance, mm")
    p.add_argument("-z", type=float, default=0.0, help="jog: Z distance, mm")
    p.add_argument("--feed", type=float, default=500.0, help="jog feed, mm/min")
    p.add_argument("--axes", default="XYZ", help="zero: axes whose G54 work zero is set here (default XYZ)")
    p.add_argument("--timeout", type=float, default=120.0, help="s to wait for motion to end or an answer "
                                                                "(homing is slow)")
    p.set_defaults(func=run)


def _fmt(v: tuple[float, float, float] | None) -> str:
    return "-" if v is None else ",".join(f"{c:.3f}" for c in v)


def _envelope(ctl: MachineController, profile: MachineProfile, explicit: bool) -> MachineProfile:
    """The travel envelope a jog must stay in: the profile's, or the controller's $130-$132 (GRBL)."""
    info = ctl.submit(ctl.backend.machine_info).result(30)
    if not info.settings:
        return profile
    merged = profile.with_grbl_settings(info.settings)
    return replace(merged, envelope=profile.envelope) if explicit else merged


def _status(ctl: MachineController, url: str) -> int:
    s = ctl.wait(lambda s: s.state != "Unknown", 10)
    info = None
    if actions.base_state(s) in ("Idle", "Alarm"):
        info = ctl.submit(ctl.backend.machine_info).result(30)
        count = s.status_count
        s = ctl.wait(lambda x: x.status_count > count, 5)     # a report after the offsets are known
    kind = ctl.backend.kind
    version = (info.version if info else "") or s.version or "?"
    print(f"{url}: {'Grbl ' if kind == 'grbl' else ''}{version}  {s.state}  MPos {_fmt(s.mpos)}  "
          f"WPos {_fmt(s.wpos)}" + (f"  Ov {s.overrides[0]}/{s.overrides[1]}/{s.overrides[2]} %"
                                    if kind == "grbl" else ""))
    if info and info.settings:
        st = info.settings
        print(f"  travel X{st.get(130, 0):g} Y{st.get(131, 0):g} Z{st.get(132, 0):g} mm, max rate "
              f"{st.get(110, 0):g}/{st.get(111, 0):g}/{st.get(112, 0):g} mm/min, accel "
              f"{st.get(120, 0):g}/{st.get(121, 0):g}/{st.get(122, 0):g} mm/s^2")
    if actions.base_state(s) == "Alarm":
        print("  in Alarm: `cellctl machine home` or `cellctl machine unlock`", file=sys.stderr)
    return 0


def run(args: argparse.Namespace) -> int:
    profile = load_profile(args.machine)
    backend = open_backend(profile, url=args.port, baud=args.baud, regmap=args.profile)
    url = backend.url
    ctl = MachineController(backend)
    ctl.open()
    try:
        if args.action == "status":
            return _status(ctl, url)
        snap: MachineSnapshot
        if args.action == "reset":
            snap = actions.reset(ctl)
            print(f"{url}: soft reset; state {snap.state}")
            return 0
        if args.action == "unlock":
            snap = actions.unlock(ctl, args.timeout)
        elif args.action == "home":
            snap = actions.home(ctl, args.timeout)
        elif args.action == "jog":
            if not (args.x or args.y or args.z):
                raise ConfigError("jog: give a distance with -x, -y or -z (mm)")
            actions.ready_for(ctl, "jog", args.timeout)          # $$ is answered only while Idle
            env = _envelope(ctl, profile, args.machine is not None and Path(args.machine).is_file()).envelope
            snap = actions.jog(ctl, args.x, args.y, args.z, args.feed, args.timeout, envelope=env)
        else:
            snap = actions.zero(ctl, args.axes, args.timeout)
        print(f"{url}: {args.action} ok; state {snap.state}, MPos {_fmt(snap.mpos)}, WPos {_fmt(snap.wpos)}")
        return 0
    except KeyboardInterrupt:    # Ctrl-C: the motion must not go on without the operator
        (ctl.jog_cancel() if args.action == "jog" else ctl.stop()).result(5)
        raise
    finally:
        ctl.close()


__all__ = ["register", "run"]
