"""``cellctl tui [JOB | PROGRAM] [--port URL] [--sim [SCENE] [--modbus]]``: the operator's terminal UI.

Screens (keys 1-6): Job, Capture, Model, Flatten, Toolpath, Cut. Everywhere: space feed hold,
ctrl+x soft reset, x stop, r resume, a re-arm after an alarm or a lost link, c cancel the running
stage, q quit (holds the machine first, then asks). Job: n run next, e run to the end, f rerun the
selected stage, p edit its parameters. Capture: t exclude / include a frame, g grab frames, n rerun
calibrate and reconstruct. Cut: d dry run, s real cut (asks; needs a passed dry run of the same
program), arrows / PgUp / PgDn jog one step, j jog step (0.1 / 1 / 10 mm), k jog cancel,
+ / - / 0 feed override, h home, u unlock. ``--sim`` starts the GRBL simulator (``--modbus``: the
Modbus one) and the synthetic camera and makes a job in a temporary folder: nothing needs hardware.
"""

from __future__ import annotations

import argparse
import contextlib
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

from cellctl.errors import ConfigError, EnvelopeError
from cellctl.machine import Job, MachineController
from cellctl.machine.backend import MachineBackend
from cellctl.machine.preflight import preflight
from cellctl.profile import MachineProfile, load_profile
from drivers.grbl.program import read_program

SIM_SPEED = 20.0   # simulated seconds per real second in --sim (a try-out, not a timing test)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tui", help="the operator's terminal UI: run the cell from frames to cut",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("target", nargs="?", metavar="JOB|PROGRAM",
                   help="a job folder (made when missing, with --frames / --camera), or a G-code file to cut")
    p.add_argument("--port", help="machine link: device path, pty path, pyserial URL, tcp:// or rtu:// "
                                  "(default: the machine profile's)")
    p.add_argument("--baud", type=int, help="baud rate (default: the machine profile's)")
    p.add_argument("--machine", help="machine profile TOML (its envelope wins over the controller's $130-$132)")
    p.add_argument("--regmap", help="Modbus register map TOML (Modbus machines)")
    p.add_argument("--frames", help="with a new JOB: import frames from this folder")
    p.add_argument("--camera", help="with a new JOB: grab frames from this camera URL")
    p.add_argument("--sim", nargs="?", const="saddle", metavar="SCENE",
                   help="try-out: simulators and a synthetic capture of SCENE (default saddle) in a temp job")
    p.add_argument("--modbus", action="store_true", help="with --sim: the Modbus cutter simulator, not GRBL")
    p.add_argument("--jog-feed", type=float, default=500.0, help="jog feed, mm/min")
    p.set_defaults(func=run)


def is_modbus(url: str | None, profile: MachineProfile) -> bool:
    return bool(url and url.startswith(("tcp://", "rtu://"))) or profile.controller == "modbus"


def make_backend(url: str, profile: MachineProfile, baud: int | None = None,
                 regmap: str | None = None, job_dir: Path | None = None) -> MachineBackend:
    """The GRBL or Modbus backend for ``url`` (a tcp:// or rtu:// URL means Modbus)."""
    try:
        from cellctl.machine.factory import open_backend
    except ImportError:
        open_backend = None   # the one machine layer is not merged yet: the two backends directly
    if open_backend is not None:
        return open_backend(profile, url=url, baud=baud, regmap=regmap)
    if is_modbus(url, profile):
        from cellctl.modbus_profiles import load_regmap
        from drivers.modbus.machine import ModbusMachine

        return ModbusMachine(url, load_regmap(regmap), profile, job_dir=job_dir)
    from cellctl.machine.grbl import GrblMachine

    return GrblMachine(url, baud or profile.baud, rx_size=profile.rx_buffer)


def job_maker(ctl: MachineController, profile: MachineProfile, keep_envelope: bool
              ) -> Callable[[Path, bool], Job | None]:
    """Pre-flight a program against the controller's settings and offsets (GRBL: $$ and $#; Modbus:
    the profile's work origin) and its position; :class:`EnvelopeError` for a move outside the envelope.

    ``make(path, check)`` returns the Job (``check``: Grbl's $C check mode); for a check on a machine
    without a check mode it returns None once the pre-flight passed. Runs on a worker thread.
    """
    backend = ctl.backend
    grbl = hasattr(backend, "read_info")

    def make(path: Path, check: bool) -> Job | None:
        if grbl:
            offsets = ctl.submit(lambda: (backend.read_info(), backend.link.offsets())[1]).result(30)  # type: ignore[attr-defined]
            prof = profile.with_grbl_settings(backend.settings)  # type: ignore[attr-defined]
            if keep_envelope:
                prof = replace(prof, envelope=profile.envelope)
            wcs = {k: v for k, v in offsets.items() if k.startswith("G5")}
            g92 = offsets.get("G92", (0.0, 0.0, 0.0))
        else:
            prof, wcs, g92 = profile, {"G54": profile.work_origin}, (0.0, 0.0, 0.0)
        start = ctl.snapshot().mpos or (0.0, 0.0, 0.0)
        pre = preflight(read_program(path), prof.envelope, prof.kinematics, wcs=wcs, g92=g92, start=start)
        if not pre.ok:
            raise EnvelopeError(pre.envelope_message(str(path)), line=pre.envelope[0].line)
        if check and not grbl:
            return None
        return Job(lines=read_program(path), total=pre.lines_total, name=path.name, check=check,
                   time_marks=pre.time_marks, estimate_s=pre.estimate_s)

    return make


@contextlib.contextmanager
def simulated_cell(scene: str, modbus: bool, profile: MachineProfile) -> Iterator[tuple[str, Path]]:
    """Start the machine simulator (GRBL on a pty, or Modbus on 127.0.0.1) and make a job of a synthetic
    capture of ``scene`` in a temporary folder; yields (machine URL, job folder). Both go on exit."""
    with tempfile.TemporaryDirectory(prefix="cellctl-sim-") as tmp:
        root = Path(tmp)
        log = root / "executed.jsonl"
        if modbus:
            from simulators.modbus.server import ModbusCutterSimulator, SimConfig

            sim: Any = ModbusCutterSimulator(SimConfig(tcp=("127.0.0.1", 0), time_scale=SIM_SPEED, executed_log=log))
        else:
            from simulators.grbl import GrblSimulator, SimConfig as GrblConfig

            sim = GrblSimulator(GrblConfig(time_scale=SIM_SPEED, executed_log=str(log)))
        url = sim.start()
        try:
            yield url, root
        finally:
            sim.stop()


def open_or_make_job(path: Path, args: argparse.Namespace) -> Any:
    from cellctl.cell import create_job, open_job

    if (path / "job.toml").is_file():
        return open_job(path)
    if args.frames or args.camera:
        return create_job(path, frames=Path(args.frames) if args.frames else None, camera=args.camera,
                          machine=Path(args.machine) if args.machine else None)
    raise ConfigError(f"{path}: not a job folder; make one with cellctl tui {path} --frames FOLDER "
                      "(or --camera URL), or try cellctl tui --sim")


def run(args: argparse.Namespace) -> int:
    from cellctl.tui import CellApp

    profile = load_profile(args.machine)
    if args.modbus and not args.sim:
        raise ConfigError("--modbus goes with --sim (for a real Modbus machine give --port tcp://HOST:PORT)")
    if args.sim:
        from simulators.camera.scenes import SCENES

        if args.sim not in SCENES:
            raise ConfigError(f"--sim {args.sim}: no such scene (choose from {', '.join(sorted(SCENES))})")
        if args.modbus and profile.controller != "modbus":
            profile = replace(profile, controller="modbus")
        with simulated_cell(args.sim, args.modbus, profile) as (url, root):
            from cellctl.cell import create_job

            job = create_job(root / "job", sim=args.sim, machine=Path(args.machine) if args.machine else None)
            return _run_app(CellApp, args, profile, url, job=job, job_dir=root)
    target = Path(args.target) if args.target else None
    if target is not None and target.is_file():
        return _run_app(CellApp, args, profile, args.port or profile.port, program=target)
    if target is None:
        raise ConfigError("give a job folder, a G-code file, or --sim to try the cell on the simulators")
    job = open_or_make_job(target, args)
    return _run_app(CellApp, args, profile, args.port or profile.port, job=job, job_dir=target)


def _run_app(app_cls: type, args: argparse.Namespace, profile: MachineProfile, url: str, *,
             job: Any = None, program: Path | None = None, job_dir: Path | None = None) -> int:
    backend = make_backend(url, profile, args.baud, args.regmap, job_dir)
    ctl = MachineController(backend)
    kind = "Modbus" if is_modbus(url, profile) else "GRBL"
    app = app_cls(ctl, job=job, program=program, profile=profile, kind=kind, jog_feed=args.jog_feed,
                  make_job=job_maker(ctl, profile, args.machine is not None))
    return int(app.run() or 0)
