"""Logging set-up shared by the CLI, the TUI and the simulators."""

from __future__ import annotations

import logging
import os
import sys

FORMAT = "%(asctime)s %(levelname)-7s %(name)s: %(message)s"


class _CurrentStderr(logging.StreamHandler):  # type: ignore[type-arg]
    """Writes to whatever ``sys.stderr`` is when a record arrives (tests and UIs swap it)."""

    @property  # type: ignore[override]
    def stream(self):  # type: ignore[no-untyped-def]
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:  # type: ignore[no-untyped-def]
        pass


#: loggers of this project; at verbosity 0 the console shows only these (a library's own warnings —
#: ezdxf's by the hundred on a real drawing — go to the log file, and to the console with -v)
OWN = ("cellctl", "drivers", "simulators")


def _own(record: logging.LogRecord) -> bool:
    return record.name.split(".", 1)[0] in OWN


def setup_logging(verbosity: int = 0, logfile: str | os.PathLike[str] | None = None) -> list[logging.Handler]:
    """Configure the root logger.

    ``verbosity`` 0 shows warnings, 1 info, 2 debug. Warnings go to stderr as
    one line each (third-party loggers only from verbosity 1); a ``logfile`` additionally receives
    everything at debug level.
    Returns the handlers installed (for :func:`teardown_logging`).
    """
    level = {0: logging.WARNING, 1: logging.INFO}.get(verbosity, logging.DEBUG)
    root = logging.getLogger()
    root.handlers.clear()
    root.setLevel(logging.DEBUG if logfile else level)
    console = _CurrentStderr()
    console.setLevel(level)
    if verbosity == 0:
        console.addFilter(_own)
    console.setFormatter(logging.Formatter("%(levelname)s: %(message)s" if verbosity == 0 else FORMAT))
    root.addHandler(console)
    if logfile:
        fh = logging.FileHandler(logfile)
        fh.setLevel(logging.DEBUG)
        fh.setFormatter(logging.Formatter(FORMAT))
        root.addHandler(fh)
    return list(root.handlers)


def teardown_logging(handlers: list[logging.Handler]) -> None:
    """Remove (and close) what :func:`setup_logging` installed, e.g. after an in-process CLI call."""
    root = logging.getLogger()
    for h in handlers:
        root.removeHandler(h)
        h.close()
