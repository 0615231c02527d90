"""``cellctl ba PROBLEM.txt``: solve a "Bundle Adjustment in the Large" problem with cellctl's BA."""

from __future__ import annotations

import argparse
import json

from cellctl.errors import ConfigError
from cellctl.fsio import atomic_write_text
from cellctl.photogrammetry.ba import BAOptions
from cellctl.photogrammetry.bal import bal_report, load_bal, solve_bal
from cellctl.photogrammetry.robust import LOSSES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ba", help="bundle-adjust a BAL problem (Bundle Adjustment in the Large format)")
    p.add_argument("problem", metavar="PROBLEM.txt", help="BAL problem file")
    p.add_argument("--report", metavar="FILE.json", help="write the report (costs px^2, time s) here")
    p.add_argument("--loss", choices=LOSSES, default="none", help="robust loss (default: none)")
    p.add_argument("--loss-scale", type=float, default=1.0, metavar="PX", help="robust loss scale, px")
    p.add_argument("--max-iterations", type=int, default=100, metavar="N")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.loss_scale <= 0 or args.max_iterations <= 0:
        raise ConfigError("--loss-scale and --max-iterations must be positive")
    bal = load_bal(args.problem)
    result = solve_bal(bal, BAOptions(loss=args.loss, loss_scale=args.loss_scale,
                                      max_iterations=args.max_iterations))
    report = {"problem": str(args.problem), "loss": args.loss, **bal_report(bal, result)}
    text = json.dumps(report, indent=2)
    if args.report:
        atomic_write_text(args.report, text + "\n")
    print(f"{args.problem}: {report['n_cameras']} cameras, {report['n_points']} points, "
          f"{report['n_observations']} observations ({report['dropped_behind_camera']} behind their camera dropped)")
    print(f"cost {report['initial_cost']:.1f} -> {report['final_cost']:.1f} px^2 in {report['iterations']} iterations, "
          f"{report['time_s']:.2f} s, RMS {report['rms_px']:.3f} px ({report['termination']})")
    return 0
