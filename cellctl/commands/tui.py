"""``cellctl tui [PROGRAM] --port PORT``: the terminal UI over one machine (and one program).

Keys: s start, space feed hold, r resume, x stop, ctrl+x soft reset, u unlock ($X), h home,
a re-arm after a lost link, arrows / PgUp / PgDn jog X, Y, Z by one step, j cycles the jog step
(0.1 / 1 / 10 mm), + / - / 0 feed override, q quit. The UI never streams by itself: it sends
intents to the machine controller, which owns the link.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from cellctl.errors import ConfigError
from cellctl.machine import Job, MachineController
from cellctl.machine.grbl import GrblMachine
from cellctl.profile import load_profile
from drivers.grbl.program import count_program, read_program


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tui", help="terminal UI: watch and drive the machine and its job",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("program", nargs="?", help="G-code program to run with 's'")
    p.add_argument("--port", help="device path, pty path or pyserial URL (default: the machine profile's)")
    p.add_argument("--baud", type=int, help="baud rate (default: the machine profile's)")
    p.add_argument("--machine", help="machine profile TOML")
    p.add_argument("--jog-feed", type=float, default=500.0, help="jog feed, mm/min")
    p.set_defaults(func=run)


def job_from_file(path: Path) -> Job:
    """A lazily read program as a :class:`Job` (every line validated first)."""
    return Job(lines=read_program(path), total=count_program(path), name=path.name)


def run(args: argparse.Namespace) -> int:
    from cellctl.tui import CellApp

    profile = load_profile(args.machine)
    program = Path(args.program) if args.program else None
    if program is not None and not program.is_file():
        raise ConfigError(f"{program}: no such G-code file")
    machine = GrblMachine(args.port or profile.port, args.baud or profile.baud, rx_size=profile.rx_buffer)
    app = CellApp(MachineController(machine), program=program, make_job=job_from_file, jog_feed=args.jog_feed)
    return int(app.run() or 0)
