"""Running a ``cellctl`` command's handler in the stage's process (same validation, same outputs)."""

from __future__ import annotations

from typing import Any


def call(command: str, *argv: Any) -> None:
    """``cellctl COMMAND ARGV...`` in-process; its CellError propagates, its output goes to the log."""
    from cellctl.cli import build_parser

    parser = build_parser(command.split()[0])
    args = parser.parse_args([*command.split(), *(str(a) for a in argv)])
    args.func(args)
