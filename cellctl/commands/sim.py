"""``cellctl sim DEVICE``: run one of the built-in simulators (GRBL, Modbus cutter, camera)."""

from __future__ import annotations

import argparse
import importlib


def register(sub: argparse._SubParsersAction) -> None:
    from cellctl.cli import command_modules

    parser = sub.add_parser("sim", help="run a built-in device simulator")
    devices = parser.add_subparsers(dest="device", metavar="DEVICE")
    devices.required = True
    for name in command_modules("sim_"):
        importlib.import_module(f"cellctl.commands.{name}").register(devices)
