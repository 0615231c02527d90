"""``cellctl sim modbus``: a Modbus cutter (and optionally a VFD) on TCP 127.0.0.1 or an RTU pty."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from types import FrameType

from cellctl.errors import ConfigError


def _host_port(text: str) -> tuple[str, int]:
    """``HOST:PORT``, or a bare ``PORT`` on 127.0.0.1 (never every interface unless asked)."""
    host, _, port = text.rpartition(":")
    host = host or "127.0.0.1"
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT or PORT, got {text!r}")
    return host, int(port)


def _ints(text: str, n_min: int, n_max: int, what: str) -> list[float]:
    parts = text.split(":")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if not n_min <= len(values) <= n_max:
        raise argparse.ArgumentTypeError(f"{what}: got {text!r}")
    return values


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("modbus", help="Modbus cutter simulator (TCP or RTU on a pty)",
                       description="Serve a Modbus motion controller that executes blocks in simulated time. "
                                   "Prints the link URL (tcp://... or rtu://...) on stdout, then runs until "
                                   "interrupted.")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--tcp", type=_host_port, metavar="HOST:PORT", help="listen on TCP (a bare PORT listens on 127.0.0.1; "
                                                                        "port 0: any free port)")
    where.add_argument("--rtu", metavar="PATH", help="RTU: a symlink to create for the master's end of a pty "
                                                    "pair, or an existing port to open")
    p.add_argument("--baud", type=int, default=19200, help="RTU baud rate (bytes are paced to it; default 19200)")
    p.add_argument("--parity", choices="NEO", default="N", help="RTU parity (default N)")
    p.add_argument("--no-pacing", action="store_true", help="RTU: deliver bytes as fast as the pty allows")
    p.add_argument("--device-id", type=int, default=None, help="cutter device id (default: the register map's)")
    p.add_argument("--vfd-id", type=int, default=None, help="also serve an H100-style spindle VFD at this id")
    p.add_argument("--profile", metavar="FILE", help="register-map TOML (default: cellctl's default map)")
    p.add_argument("--machine", metavar="FILE", help="machine profile TOML for envelope and kinematics")
    p.add_argument("--time-scale", type=float, default=1.0, help="simulated seconds per real second")
    p.add_argument("--executed-log", metavar="FILE.jsonl", help="append one JSON object per executed block")
    faults = p.add_argument_group("fault injection (counted in accepted blocks)")
    faults.add_argument("--drop-after", type=int, metavar="N", help="close TCP connections after N blocks")
    faults.add_argument("--stall-after", metavar="N:T", help="after N blocks answer nothing for T s")
    faults.add_argument("--exception-after", metavar="N:CODE[:COUNT]",
                        help="after N blocks answer COUNT (default 1) requests with exception CODE")
    faults.add_argument("--corrupt-crc-after", metavar="N[:COUNT]", help="RTU: corrupt the CRC of COUNT replies")
    faults.add_argument("--freeze-after", type=int, metavar="N", help="after N blocks the controller's program "
                                                                    "halts (no motion, no heartbeat) but answers")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cellctl.modbus_profiles import load_regmap
    from cellctl.profile import load_profile
    from simulators.modbus.server import ModbusCutterSimulator, SimConfig

    if args.time_scale <= 0:
        raise ConfigError(f"--time-scale must be positive, got {args.time_scale}")
    cfg = SimConfig(
        tcp=args.tcp, rtu=args.rtu, baud=args.baud, parity=args.parity, pace=not args.no_pacing,
        device_id=args.device_id, vfd_id=args.vfd_id, regmap=load_regmap(args.profile),
        machine=load_profile(args.machine), time_scale=args.time_scale, executed_log=args.executed_log,
    )
    sim = ModbusCutterSimulator(cfg)
    f = sim.faults
    try:
        if args.drop_after is not None:
            f.drop_after_blocks = args.drop_after
        if args.freeze_after is not None:
            f.freeze_after_blocks = args.freeze_after
        if args.stall_after:
            n, t = _ints(args.stall_after, 2, 2, "--stall-after N:T")
            f.stall_after_blocks = (int(n), t)
        if args.exception_after:
            v = _ints(args.exception_after, 2, 3, "--exception-after N:CODE[:COUNT]")
            f.exception_after_blocks = (int(v[0]), int(v[1]), int(v[2]) if len(v) > 2 else 1)
        if args.corrupt_crc_after:
            v = _ints(args.corrupt_crc_after, 1, 2, "--corrupt-crc-after N[:COUNT]")
            f.corrupt_crc_after_blocks = (int(v[0]), int(v[1]) if len(v) > 1 else 1)
    except argparse.ArgumentTypeError as err:
        raise ConfigError(str(err)) from err
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    url = sim.start()
    print(url, flush=True)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        sim.stop()
    print(f"modbus simulator stopped: {sim.cutter.executed} blocks executed", file=sys.stderr)
    return 0
