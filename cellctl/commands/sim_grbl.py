"""``cellctl sim grbl``: run the Grbl 1.1h simulator on a pseudo-terminal until SIGINT/SIGTERM.

Prints the pty path on stdout (one line, flushed) so a script can read it, and
optionally makes a symlink to it (``--link``). Fault flags mirror
:class:`simulators.grbl.Faults`.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from types import FrameType
from typing import TYPE_CHECKING

from cellctl.errors import ConfigError, DeviceError

if TYPE_CHECKING:
    from simulators.grbl import SimConfig


def _pair(text: str, what: str, second: type) -> tuple[int, float | int]:
    try:
        a, b = text.split(":", 1)
        return int(a), second(b)
    except ValueError as err:
        raise ConfigError(f"{what}: expected K:{'N' if second is int else 'SECONDS'}, got {text!r}") from err


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("grbl", help="Grbl 1.1h controller simulator on a pty",
                       description="Run a simulated Grbl 1.1h controller on a pseudo-terminal.")
    p.add_argument("--link", metavar="PATH", help="also make a symlink to the pty here (e.g. /tmp/cellctl-grbl)")
    p.add_argument("--baud", type=int, default=None,
                   help="pace bytes at this baud rate, 10 bits a byte, both directions (default: unpaced)")
    p.add_argument("--time-scale", type=float, default=1.0, metavar="K",
                   help="K simulated seconds per wall second (default 1)")
    p.add_argument("--executed-log", metavar="FILE.jsonl", help="write every executed block here (JSONL)")
    p.add_argument("--settings", metavar="FILE", help="$n=value lines applied over the factory defaults")
    p.add_argument("--startup", action="append", default=[], metavar="GCODE",
                   help="a $N startup block (at most two)")
    p.add_argument("--line-time", type=float, default=0.0, metavar="SECONDS",
                   help="simulated time the firmware spends parsing a line (0.0025 ~ an AVR's 400 lines/s)")
    p.add_argument("--eeprom-byte-time", type=float, default=0.0, metavar="SECONDS",
                   help="time per EEPROM byte ($n=, G10 L2, ...); bytes arriving meanwhile are lost "
                        "(0.0034 ~ an ATmega328p; default 0: off)")
    g = p.add_argument_group("fault injection")
    g.add_argument("--close-after-lines", type=int, metavar="N", help="close the pty after answering line N")
    g.add_argument("--reset-at-line", type=int, metavar="K", help="soft reset when line K arrives")
    g.add_argument("--error-at-line", metavar="K:N", help="answer line K with error:N, do not execute it")
    g.add_argument("--drop-byte-at", type=int, metavar="B", help="lose received byte number B (0-based)")
    g.add_argument("--garble-byte-at", type=int, metavar="B", help="flip the low bit of received byte B")
    g.add_argument("--stall", metavar="K:SECONDS", help="at line K read and answer nothing for SECONDS (wall)")
    g.add_argument("--swallow-ok-at-line", type=int, metavar="K", help="execute line K but send no ok")
    p.set_defaults(func=run)


def build_config(args: argparse.Namespace) -> SimConfig:
    """The simulator configuration the command-line flags describe (settings file validated)."""
    from simulators.grbl import Faults, SimConfig, load_settings_file

    faults = Faults(
        close_after_lines=args.close_after_lines,
        reset_at_line=args.reset_at_line,
        error_at_line=_pair(args.error_at_line, "--error-at-line", int) if args.error_at_line else None,  # type: ignore[arg-type]
        drop_byte_at=args.drop_byte_at,
        garble_byte_at=args.garble_byte_at,
        stall=_pair(args.stall, "--stall", float) if args.stall else None,  # type: ignore[arg-type]
        swallow_ok_at_line=args.swallow_ok_at_line,
    )
    if len(args.startup) > 2:
        raise ConfigError("--startup: Grbl keeps at most two startup blocks")
    startup = (list(args.startup) + ["", ""])[:2]
    settings = load_settings_file(args.settings) if args.settings else {}
    return SimConfig(time_scale=args.time_scale, baud=args.baud, executed_log=args.executed_log,
                     settings=settings, startup_lines=(startup[0], startup[1]), link=args.link, faults=faults,
                     line_time=args.line_time, eeprom_byte_time=args.eeprom_byte_time,
                     keep_executed=False)  # the JSONL file is the record; memory stays flat on long runs


def run(args: argparse.Namespace) -> int:
    from simulators.grbl import GrblSimulator

    config = build_config(args)
    sim = GrblSimulator(config)
    done = threading.Event()

    def _stop(signum: int, frame: FrameType | None) -> None:
        done.set()

    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        path = sim.start()
        print(path, flush=True)
        if config.link:
            print(f"symlink {config.link} -> {path}", file=sys.stderr, flush=True)
        while not done.wait(0.2):
            if sim.error is not None:
                raise DeviceError(f"grbl simulator stopped: {sim.error}")
    finally:
        sim.stop()
        for s, h in old.items():
            signal.signal(s, h)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (``python -m cellctl.commands.sim_grbl``), same options as ``cellctl sim grbl``."""
    from cellctl.errors import CellError

    parser = argparse.ArgumentParser(prog="cellctl sim")
    register(parser.add_subparsers(dest="device", required=True))
    args = parser.parse_args(["grbl", *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args.func(args) or 0)
    except CellError as err:
        print(f"cellctl sim grbl: error: {err}", file=sys.stderr)
        return err.exit_code


if __name__ == "__main__":
    sys.exit(main())
