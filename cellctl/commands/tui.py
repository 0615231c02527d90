"""``cellctl tui [JOB | PROGRAM] [--port URL] [--sim [SCENE] [--modbus]]``: the operator's terminal UI.

Screens (keys 1-6): Job, Capture, Model, Flatten, Toolpath, Cut. Everywhere: space feed hold,
ctrl+x soft reset, x stop, r resume, a re-arm after an alarm or a lost link, c cancel the running
stage, q quit (holds the machine first, then asks). Without a job (or with a folder that is not
one) the new-job form opens: folder, source (frames folder / simulated scene / camera), machine
profile. Job: n run next, e run to the end, f rerun the selected stage, p edit its parameters,
o new job. Capture: t exclude / include a frame, n rerun calibrate and reconstruct, g grab frames
from a live camera. Cut: d dry run, s real cut (asks; needs a passed dry run of the same
program), arrows / PgUp / PgDn jog one step, j jog step (0.1 / 1 / 10 mm), k jog cancel,
+ / - / 0 feed override, h home, u unlock. ``--sim`` starts the GRBL simulator (``--modbus``: the
Modbus one) and the synthetic camera and makes a job in a temporary folder: nothing needs hardware.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import tempfile
from importlib import resources
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from cellctl.errors import ConfigError
from cellctl.machine import MachineController
from cellctl.machine.factory import backend_kind, open_backend
from cellctl.profile import MachineProfile, load_profile

SIM_SPEED = 20.0   # simulated seconds per real second in --sim (a try-out, not a timing test)


def _resolution(text: str) -> tuple[int, int]:
    from cellctl.commands.sim_camera import _resolution as parse

    return parse(text)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tui", help="the operator's terminal UI: run the cell from frames to cut",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("target", nargs="?", metavar="JOB|PROGRAM",
                   help="a job folder (made when missing, with --frames / --camera, else the new-job form "
                        "opens), or a G-code file to cut")
    p.add_argument("--port", help="machine link: device path, pty path, pyserial URL, tcp:// or rtu:// "
                                  "(default: the machine profile's)")
    p.add_argument("--baud", type=int, help="baud rate (default: the machine profile's)")
    p.add_argument("--machine", help="machine profile TOML (its envelope wins over the controller's $130-$132)")
    p.add_argument("--regmap", help="Modbus register map TOML (Modbus machines)")
    p.add_argument("--frames", help="with a new JOB: import frames from this folder")
    p.add_argument("--camera", help="with a new JOB: grab frames from this live camera (URL or device number)")
    p.add_argument("--grab", type=int, default=24, metavar="N", help="with --camera: frames to grab (default 24)")
    p.add_argument("--interval", type=float, metavar="S", help="with --camera: seconds between frames")
    p.add_argument("--sim", nargs="?", const="saddle", metavar="SCENE",
                   help="try-out: simulators and a synthetic capture of SCENE (default saddle) in a temp job")
    p.add_argument("--modbus", action="store_true", help="with --sim: the Modbus cutter simulator, not GRBL")
    p.add_argument("--sim-views", type=int, default=12, metavar="N", help="with --sim: views to render (default 12)")
    p.add_argument("--sim-resolution", type=_resolution, metavar="WxH", help="with --sim: frame size in px "
                                                                               "(default the camera simulator's)")
    p.add_argument("--sim-dir", metavar="DIR", help="with --sim: make the try-out job (and the simulator's "
                                                  "executed-block log) in DIR and keep it (default: a temp folder)")
    p.add_argument("--jog-feed", type=float, default=500.0, help="jog feed, mm/min")
    p.set_defaults(func=run)


def sim_profile_path(args: argparse.Namespace) -> Path:
    """The machine profile of the try-out: --machine, else the knife table of the simulator's kind."""
    if args.machine:
        return Path(args.machine)
    name = "modbus_table.toml" if args.modbus else "knife-table.toml"
    return Path(str(resources.files("cellctl.profiles").joinpath(name)))


@contextlib.contextmanager
def simulated_machine(modbus: bool, profile: MachineProfile, log: Path) -> Iterator[str]:
    """The machine simulator of the try-out, logging what it executes to ``log``; yields its link URL.

    GRBL: on a pty with the profile's rates, accelerations and travel as $110-$132, and G54 at the profile's work origin
    (as an operator would zero it); Modbus: a cutter on 127.0.0.1 with the profile's envelope.
    """
    if modbus:
        from simulators.modbus.server import ModbusCutterSimulator, SimConfig

        sim: Any = ModbusCutterSimulator(SimConfig(tcp=("127.0.0.1", 0), time_scale=SIM_SPEED, machine=profile,
                                                   executed_log=log))
    else:
        from simulators.grbl import GrblSimulator, SimConfig as GrblConfig

        sim = GrblSimulator(GrblConfig(time_scale=SIM_SPEED, executed_log=str(log),
                                       settings=grbl_settings(profile)))
    url = sim.start()
    try:
        yield url
    finally:
        sim.stop()


def grbl_settings(profile: MachineProfile) -> dict[int, float]:
    """The profile's kinematics and envelope as Grbl settings ($110-$112 mm/min, $120-$122 mm/s^2, $130-$132 mm)."""
    k, env = profile.kinematics, profile.envelope.limits()
    out = {110 + i: k.max_rate[i] for i in range(3)}
    out.update({120 + i: k.acceleration[i] for i in range(3)})
    out.update({130 + i: -env[i][0] for i in range(3)})
    return out


def zero_work_origin(profile: MachineProfile) -> Any:
    """After connecting a GRBL simulator: G54 = the profile's work origin (machine mm)."""
    x, y, z = profile.work_origin

    def hook(ctl: MachineController) -> None:
        if getattr(ctl.backend, "kind", "grbl") == "grbl" and hasattr(ctl.backend, "command"):
            ctl.submit(lambda: ctl.backend.command(f"G10 L2 P1 X{x:.3f} Y{y:.3f} Z{z:.3f}")).result(10)  # type: ignore[attr-defined]

    return hook


def open_or_make_job(path: Path, args: argparse.Namespace) -> Any:
    """The job at ``path``; made first with --frames / --camera; None when it is not a job (yet)."""
    from cellctl.cell import create_job, open_job

    if (path / "job.toml").is_file():
        return open_job(path)
    if args.frames or args.camera:
        if args.camera and args.interval is None:
            raise ConfigError("--camera grabs at an interval here: give --interval SECONDS")
        print(f"cellctl tui: making the job {path} …", file=sys.stderr, flush=True)
        return create_job(path, frames=Path(args.frames) if args.frames else None, camera=args.camera,
                          machine=Path(args.machine) if args.machine else None, grab=args.grab,
                          interval_s=args.interval)
    return None   # the UI offers its new-job form


def run(args: argparse.Namespace) -> int:
    profile = load_profile(args.machine)
    if args.modbus and not args.sim:
        raise ConfigError("--modbus goes with --sim (for a real Modbus machine give --port tcp://HOST:PORT)")
    if args.sim:
        return run_sim(args)
    target = Path(args.target) if args.target else None
    if target is not None and target.is_file():
        return _run_app(args, profile, args.port, program=target)
    job = open_or_make_job(target, args) if target is not None else None
    return _run_app(args, profile, args.port, job=job,
                    new_job=None if job is not None else str(target or ""))


def run_sim(args: argparse.Namespace) -> int:
    """The try-out: simulators, a synthetic capture in a temporary job, the UI over both."""
    from cellctl.cell import create_job
    from simulators.camera.scenes import SCENES

    if args.sim not in SCENES:
        raise ConfigError(f"--sim {args.sim}: no such scene (choose from {', '.join(sorted(SCENES))})")
    machine = sim_profile_path(args)
    profile = load_profile(machine)
    opts: dict[str, Any] = {"calib_views": max(5, min(12, args.sim_views))}
    if args.sim_resolution:
        opts["resolution"] = list(args.sim_resolution)
    with contextlib.ExitStack() as stack:
        if args.sim_dir:
            root = Path(args.sim_dir)
            root.mkdir(parents=True, exist_ok=True)
        else:
            root = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="cellctl-sim-")))
        print(f"cellctl tui --sim: rendering a synthetic capture of {args.sim} ({args.sim_views} views) "
              f"in {root} …", file=sys.stderr, flush=True)
        if (root / "job" / "job.toml").is_file():   # a kept try-out: go on with it
            from cellctl.cell import open_job

            job: Any = open_job(root / "job")
        else:
            job = create_job(root / "job", sim=args.sim, machine=machine, grab=args.sim_views, sim_options=opts)
        with simulated_machine(args.modbus, profile, root / "executed.jsonl") as url:
            return _run_app(args, profile, url, job=job, on_connected=zero_work_origin(profile))


def _run_app(args: argparse.Namespace, profile: MachineProfile, url: str | None, *, job: Any = None,
             program: Path | None = None, on_connected: Any = None, new_job: str | None = None) -> int:
    from cellctl.tui import CellApp

    ctl = MachineController(open_backend(profile, url=url, baud=args.baud, regmap=args.regmap))
    kind = "Modbus" if backend_kind(profile, url) == "modbus" else "GRBL"
    app = CellApp(ctl, job=job, program=program, profile=profile, kind=kind, jog_feed=args.jog_feed,
                  on_connected=on_connected, new_job=new_job)
    app.run()
    return int(app.return_code or 0)
