"""``cellctl profile``: show the machine profile in force (default or ``--machine FILE``)."""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict

from cellctl.profile import load_profile


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("profile", help="show a machine profile (the built-in default if none given)")
    p.add_argument("--machine", metavar="PROFILE.toml", help="machine profile file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    prof = load_profile(args.machine)
    print(json.dumps(asdict(prof), indent=2))
    return 0
