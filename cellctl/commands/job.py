"""``cellctl job new|grab|status|set|exclude|params``: the capture-to-cut job folder (see cellctl.cell)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _resolution(text: str) -> list[int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"resolution {text!r} is not WxH, e.g. 3072x2048") from None
    return [w, h]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("job", help="make and inspect a capture-to-cut job folder")
    jsub = p.add_subparsers(dest="job_command", metavar="ACTION")
    jsub.required = True
    n = jsub.add_parser("new", help="a new job: job.toml, the machine profile, the frames")
    n.add_argument("job", metavar="JOB", help="job folder to create")
    src = n.add_mutually_exclusive_group(required=True)
    src.add_argument("--frames", metavar="DIR", help="import the frames of this folder (copied, checksummed)")
    src.add_argument("--camera", metavar="SOURCE", help="grab frames from a camera: index, /dev/videoN, URL or video file")
    src.add_argument("--sim", metavar="SCENE", help="render a synthetic scene (cellctl sim camera)")
    n.add_argument("--machine", metavar="PROFILE.toml", help="machine profile, copied in (default: built-in)")
    n.add_argument("--camera-cal", metavar="camera.json", help="use this calibration instead of calibrating")
    n.add_argument("--outline", metavar="OUTLINE.json", help="the part's outline in base-plate x, y (mm; JSON or CSV, "
                   "as `cellctl model --outline`): the surface is continued to it and it is the cut outline")
    n.add_argument("--grab", type=int, default=24, metavar="N", help="frames to grab / views to render (24)")
    n.add_argument("--interval", type=float, metavar="S", help="--camera: grab every S seconds (default: on Enter)")
    n.add_argument("--seed", type=int, help="--sim: random seed")
    n.add_argument("--resolution", type=_resolution, help="--sim: WxH px")
    n.add_argument("--calib-views", type=int, help="--sim: calibration board frames")
    n.add_argument("--dot-pitch", type=float, help="--sim: projected dot pitch, mm")
    n.add_argument("--edge-inset", type=float, metavar="MM",
                   help="--sim: edge targets' centres MM inside the rim (default 3, or twice the dot radius; 0: none)")
    n.set_defaults(func=run_new)
    g = jsub.add_parser("grab", help="grab more frames from a live camera into a job (import and after go stale)")
    g.add_argument("job", metavar="JOB")
    g.add_argument("--camera", metavar="SOURCE", required=True,
                   help="camera: index, /dev/videoN, URL or video file")
    g.add_argument("--count", type=int, default=1, metavar="N", help="frames to grab (1)")
    g.add_argument("--interval", type=float, default=1.0, metavar="S", help="seconds between frames (1.0)")
    g.set_defaults(func=run_grab)
    s = jsub.add_parser("status", help="the stage graph: fresh / stale / failed / never run, with key figures")
    s.add_argument("job", metavar="JOB")
    s.set_defaults(func=run_status)
    e = jsub.add_parser("set", help="set a stage parameter, e.g. cellctl job set JOB cam.kerf 0.3")
    e.add_argument("job", metavar="JOB")
    e.add_argument("param", metavar="STAGE.NAME")
    e.add_argument("value")
    e.set_defaults(func=run_set)
    x = jsub.add_parser("exclude", help="leave a frame out of calibrate/reconstruct (--include: put it back)")
    x.add_argument("job", metavar="JOB")
    x.add_argument("frame")
    x.add_argument("--include", action="store_true")
    x.set_defaults(func=run_exclude)
    r = jsub.add_parser("params", help="every stage parameter with its value, default and unit")
    r.add_argument("job", metavar="JOB")
    r.set_defaults(func=run_params)


def run_new(args: argparse.Namespace) -> int:
    from cellctl.cell import create_job

    sim_opts = {k: v for k, v in (("seed", args.seed), ("resolution", args.resolution),
                                   ("calib_views", args.calib_views), ("dot_pitch", args.dot_pitch),
                                   ("edge_inset", args.edge_inset)) if v is not None}
    if sim_opts and not args.sim:
        from cellctl.errors import ConfigError

        raise ConfigError(f"--{next(iter(sim_opts)).replace('_', '-')} goes with --sim")

    def key(k: int) -> bool:
        print(f"frame {k + 1}/{args.grab}: Enter to grab, q + Enter to stop", file=sys.stderr, flush=True)
        return sys.stdin.readline().strip().lower() not in ("q", "quit")

    job = create_job(Path(args.job), frames=Path(args.frames) if args.frames else None, camera=args.camera,
                     sim=args.sim, machine=Path(args.machine) if args.machine else None,
                     camera_cal=Path(args.camera_cal) if args.camera_cal else None, grab=args.grab,
                     interval_s=args.interval, sim_options=sim_opts or None,
                     wait_key=key if args.camera and args.interval is None else None,
                     outline=Path(args.outline) if args.outline else None)
    frames = job.frames()
    print(f"job {job.root}: {len(frames)} frames, machine {job.doc()['machine']['name']}; "
          f"run it with: cellctl run {job.root}")
    return 0


def run_grab(args: argparse.Namespace) -> int:
    from cellctl.cell import open_job
    from cellctl.errors import ConfigError

    if args.count < 1 or args.interval < 0:
        raise ConfigError(f"--count {args.count} --interval {args.interval}: give at least 1 frame, a gap >= 0 s")
    names = open_job(Path(args.job)).add_frames(args.camera, args.count, args.interval)
    print(f"grabbed {len(names)} frames into {Path(args.job) / 'frames'}: {', '.join(names)}; "
          f"import and the stages after it are stale")
    return 0


def format_status(states) -> str:  # type: ignore[no-untyped-def]
    rows = [("stage", "state", "time", "key figures")]
    for s in states:
        figs = ", ".join(f"{k} {_fmt(v, 'x' if k.startswith('size') else '/')}" for k, v in s.figures.items()
                         if k != "program_sha256")
        if s.error and s.state == "failed":
            figs = s.error
        rows.append((s.name, s.state if s.state != "never" else "never run",
                     f"{s.duration_s:.1f} s" if s.duration_s is not None else "-", figs))
    w = [max(len(r[i]) for r in rows) for i in range(3)]
    return "\n".join(f"{r[0]:<{w[0]}}  {r[1]:<{w[1]}}  {r[2]:>{w[2]}}  {r[3]}".rstrip() for r in rows)


def _fmt(v, sep: str = "/") -> str:  # type: ignore[no-untyped-def]
    """A key figure for the table: 4 significant digits; a list joined by ``sep`` (sizes: "x")."""
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return sep.join(_fmt(x) for x in v)
    return str(v)


def run_status(args: argparse.Namespace) -> int:
    from cellctl.cell import open_job

    print(format_status(open_job(Path(args.job)).status()))
    return 0


def run_set(args: argparse.Namespace) -> int:
    from cellctl.cell import open_job
    from cellctl.errors import ConfigError

    stage, _, name = args.param.partition(".")
    if not name:
        raise ConfigError(f"{args.param}: give STAGE.NAME, e.g. cam.kerf")
    value = open_job(Path(args.job)).set_param(stage, name, args.value)
    print(f"{stage}.{name} = {value}")
    return 0


def run_exclude(args: argparse.Namespace) -> int:
    from cellctl.cell import open_job

    open_job(Path(args.job)).exclude_frame(args.frame, not args.include)
    print(f"{args.frame}: {'included' if args.include else 'excluded'}")
    return 0


def run_params(args: argparse.Namespace) -> int:
    from cellctl.cell import STAGES, open_job

    job = open_job(Path(args.job))
    for stage in STAGES:
        vals = job.params(stage)
        for sp in job.param_specs(stage):
            unit = f" {sp.unit}" if sp.unit else ""
            print(f"{stage}.{sp.name} = {vals[sp.name]!r}{unit}  (default {sp.default!r}) {sp.help}".rstrip())
    return 0
