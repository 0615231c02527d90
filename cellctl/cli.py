"""The ``cellctl`` command line.

Subcommands are discovered: every module in :mod:`cellctl.commands` that
defines ``register(subparsers)`` adds one (modules named ``sim_*`` register
under ``cellctl sim``). A command's handler is ``args.func(args) -> int``.

Errors reach the operator as one line on stderr and a non-zero exit status;
``-v``/``-vv`` add logging, ``--traceback`` shows the Python traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys
from collections.abc import Sequence

from cellctl import commands
from cellctl.errors import CellError
from cellctl.log import setup_logging, teardown_logging

log = logging.getLogger("cellctl")


def command_modules(prefix: str = "") -> list[str]:
    """Names of the modules in :mod:`cellctl.commands` whose name starts with ``prefix``."""
    names = [m.name for m in pkgutil.iter_modules(commands.__path__) if not m.name.startswith("_")]
    if prefix:
        return sorted(n for n in names if n.startswith(prefix))
    return sorted(n for n in names if not n.startswith("sim_"))


def requested_command(argv: Sequence[str]) -> str | None:
    """The subcommand named in ``argv`` (skipping the global options), or None."""
    args = iter(argv)
    for arg in args:
        if arg == "--log-file":
            next(args, None)
        elif not arg.startswith("-"):
            return arg
    return None


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The full parser; with ``only`` naming a known command, just that one is imported.

    Importing one command instead of all keeps start-up fast: the stages behind the other
    commands pull in OpenCV, SciPy, trimesh and ezdxf.
    """
    parser = argparse.ArgumentParser(prog="cellctl", description="Capture-to-cut cell controller.")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging (-vv for debug)")
    parser.add_argument("--log-file", help="also write a debug log to this file")
    parser.add_argument("--traceback", action="store_true", help="show Python tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    names = command_modules()
    for name in [only] if only in names else names:
        module = importlib.import_module(f"cellctl.commands.{name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(requested_command(argv))
    args = parser.parse_args(argv)
    handlers = setup_logging(args.verbose, args.log_file)
    try:
        return int(args.func(args) or 0)
    except CellError as err:
        if args.traceback:
            raise
        print(f"cellctl {args.command}: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print(f"cellctl {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 1
    except Exception as err:  # last resort: still one line for the operator
        if args.traceback:
            raise
        log.debug("internal error", exc_info=True)
        print(f"cellctl {args.command}: internal error: {type(err).__name__}: {err} (rerun with --traceback)",
              file=sys.stderr)
        return 70
    finally:
        teardown_logging(handlers)


if __name__ == "__main__":
    sys.exit(main())
