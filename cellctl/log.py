"""Logging set-up shared by the CLI, the TUI and the simulators."""

from __future__ import annotations

import logging
import os
import sys

FORMAT = "%(asctime)s %(levelname)-7s %(name)s: %(message)s"


def setup_logging(verbosity: int = 0, logfile: str | os.PathLike[str] | None = None) -> None:
    """Configure the root logger.

    ``verbosity`` 0 shows warnings, 1 info, 2 debug. Warnings go to stderr as
    one line each; a ``logfile`` additionally receives everything at debug level.
    """
    level = {0: logging.WARNING, 1: logging.INFO}.get(verbosity, logging.DEBUG)
    root = logging.getLogger()
    root.handlers.clear()
    root.setLevel(logging.DEBUG if logfile else level)
    console = logging.StreamHandler(sys.stderr)
    console.setLevel(level)
    console.setFormatter(logging.Formatter("%(levelname)s: %(message)s" if verbosity == 0 else FORMAT))
    root.addHandler(console)
    if logfile:
        fh = logging.FileHandler(logfile)
        fh.setLevel(logging.DEBUG)
        fh.setFormatter(logging.Formatter(FORMAT))
        root.addHandler(fh)
