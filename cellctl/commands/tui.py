"""``cellctl tui [PROGRAM] --port PORT``: the terminal UI over one machine (and one program).

Keys: s start, space feed hold, r resume, x stop, ctrl+x soft reset, u unlock ($X), h home,
a re-arm after a lost link, arrows / PgUp / PgDn jog X, Y, Z by one step, j cycles the jog step
(0.1 / 1 / 10 mm), + / - / 0 feed override, q quit. The UI never streams by itself: it sends
intents to the machine controller, which owns the link. Before a job starts, the same
pre-flight as ``cellctl stream`` runs against the controller's own settings and offsets: a
program with a move outside the travel envelope is refused.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from cellctl.errors import ConfigError, EnvelopeError
from cellctl.machine import Job, MachineBackend, MachineController
from cellctl.machine.factory import open_backend
from cellctl.machine.preflight import preflight
from cellctl.profile import MachineProfile, load_profile
from drivers.grbl.program import read_program


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tui", help="terminal UI: watch and drive the machine and its job",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("program", nargs="?", help="G-code program to run with 's'")
    p.add_argument("--port", help="device path, pty path or pyserial URL; tcp:// or rtu:// for a Modbus cutter "
                                  "(default: the machine profile's)")
    p.add_argument("--baud", type=int, help="baud rate (default: the machine profile's)")
    p.add_argument("--machine", help="machine profile TOML (its envelope wins over the controller's $130-$132)")
    p.add_argument("--jog-feed", type=float, default=500.0, help="jog feed, mm/min")
    p.set_defaults(func=run)


def job_maker(ctl: MachineController, machine: MachineBackend, profile: MachineProfile,
              keep_envelope: bool) -> Callable[[Path], Job]:
    """Build jobs after pre-flight against the controller's settings ($$), offsets ($#) and position.

    Runs on a worker thread (it waits for the controller); raises :class:`EnvelopeError` for a
    program that would leave the travel envelope.
    """

    def make(path: Path) -> Job:
        info = ctl.submit(machine.machine_info).result(30)
        prof = profile.with_grbl_settings(info.settings) if info.settings else profile
        if keep_envelope:
            prof = replace(prof, envelope=profile.envelope)
        start = ctl.snapshot().mpos or (0.0, 0.0, 0.0)
        pre = preflight(read_program(path), prof.envelope, prof.kinematics, wcs=info.wcs, g92=info.g92, start=start)
        if not pre.ok:
            raise EnvelopeError(pre.envelope_message(str(path)), line=pre.envelope[0].line)
        return Job(lines=read_program(path), total=pre.lines_total, name=path.name,
                   time_marks=pre.time_marks, estimate_s=pre.estimate_s)

    return make


def run(args: argparse.Namespace) -> int:
    from cellctl.tui import CellApp

    profile = load_profile(args.machine)
    program = Path(args.program) if args.program else None
    if program is not None and not program.is_file():
        raise ConfigError(f"{program}: no such G-code file")
    machine = open_backend(profile, url=args.port, baud=args.baud)
    ctl = MachineController(machine)
    app = CellApp(ctl, program=program, make_job=job_maker(ctl, machine, profile, args.machine is not None),
                  jog_feed=args.jog_feed)
    return int(app.run() or 0)
