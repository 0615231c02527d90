"""``cellctl stream FILE``: pre-flight, then stream a G-code program to the machine (GRBL or Modbus).

The machine comes from the profile (``--machine``: its ``controller`` and ``port``), or ``--port``
(a GRBL serial port, pty or pyserial URL) or ``--modbus URL`` (``tcp://`` / ``rtu://``). Both kinds
run one code path (:func:`cellctl.job.runner.run_stream`): the same pre-flight, journal, ``--resume``,
``--check``, report keys and exit codes. Progress goes to stderr; the report JSON and the journal stay
intact whatever happens.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cellctl.errors import ConfigError
from cellctl.job.report import base_report, write_report
from cellctl.job.runner import StreamOptions, run_stream
from cellctl.machine import MachineBackend
from cellctl.machine.factory import is_modbus_url, open_backend
from cellctl.profile import MachineProfile, load_profile


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("stream", help="stream a G-code program to the machine (GRBL or Modbus)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("file", help="G-code program")
    p.add_argument("--machine", help="machine profile TOML (controller, port, travel envelope, safe Z); default: "
                                     "the built-in profile (GRBL: envelope from the controller's $130-$132)")
    p.add_argument("--port", help="GRBL: device path, pty path or pyserial URL (default: the profile's)")
    p.add_argument("--modbus", metavar="URL", help="Modbus cutter: tcp://HOST:PORT or "
                                                  "rtu://PATH?baud=19200&parity=N&id=1 (default: the profile's)")
    p.add_argument("--profile", metavar="REGMAP.toml", help="Modbus register map (default: cellctl's default map)")
    p.add_argument("--baud", type=int, help="serial baud rate: GRBL, or Modbus RTU (default: the profile's / URL's)")
    p.add_argument("--rx-size", type=int, help="GRBL RX buffer, bytes (128 Grbl, 1024 grblHAL)")
    p.add_argument("--status-timeout", type=float, help="s without an answer = link lost (default 3; Modbus: also "
                                                        "the heartbeat, default 3, and request retries, default 10)")
    p.add_argument("--check", action="store_true", help="move nothing; list every error (GRBL: $C; Modbus: the "
                                                        "translation, then a dry run on the cutter simulator)")
    p.add_argument("--journal", metavar="DIR", help="job journal folder (enables --resume)")
    p.add_argument("--resume", action="store_true", help="resume the job journalled in --journal DIR")
    p.add_argument("--resume-from", type=int, metavar="LINE", help="with --resume: restart at this source line (GRBL)")
    p.add_argument("--report", metavar="FILE.json", help="write the run report here")
    p.add_argument("--no-estimate", action="store_true", help="skip the run-time estimate (faster pre-flight)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=run)


def _say(text: str) -> None:
    print(f"cellctl stream: {text}", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    opts = StreamOptions(check=args.check, journal=Path(args.journal) if args.journal else None,
                         resume=args.resume, resume_from=args.resume_from,
                         report=Path(args.report) if args.report else None, quiet=args.quiet,
                         estimate=not args.no_estimate, echo=_say)
    profile = load_profile(args.machine)
    try:
        backend = _backend(args, profile)
    except ConfigError as err:    # refused before anything ran: the report still says why
        write_report(opts.report, {**base_report(Path(args.file), profile, opts), "failure": str(err)})
        raise
    run_stream(Path(args.file), profile, opts, backend=backend)
    return 0


def _backend(args: argparse.Namespace, profile: MachineProfile) -> MachineBackend:
    if args.port and args.modbus:
        raise ConfigError("--port names a GRBL port, --modbus a Modbus cutter: give one")
    if args.modbus and not is_modbus_url(args.modbus):
        raise ConfigError(f"--modbus {args.modbus}: expected tcp://HOST:PORT or rtu://PATH?baud=N")
    if args.port and is_modbus_url(args.port):
        raise ConfigError(f"--port {args.port}: a Modbus link goes with --modbus")
    try:
        return open_backend(profile, url=args.modbus or args.port, baud=args.baud, rx_size=args.rx_size,
                            status_timeout=args.status_timeout, regmap=args.profile)
    except ConfigError as err:
        raise ConfigError(_option_names(str(err))) from err


def _option_names(message: str) -> str:
    """The factory's words for its keywords, as this command's options."""
    for word, option in (("rx size", "--rx-size"), ("baud does", "--baud does"), ("a register map (", "--profile (")):
        message = message.replace(word, option, 1) if message.startswith(word) else message
    return message


__all__ = ["register", "run"]
