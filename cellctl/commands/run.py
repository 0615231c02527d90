"""``cellctl run JOB [--until STAGE] [--from STAGE] [--force STAGE] [--cut]``: run what is stale.

Prints each stage as it starts and ends, then the stage table and where the report is. The cut
stage always makes a dry run first (GRBL check mode, or the simulator); ``--cut`` then cuts.
"""

from __future__ import annotations

import argparse
import logging
import re
import sys
import time
from pathlib import Path

from cellctl.errors import CellError

log = logging.getLogger("cellctl.run")

STAGE_NAMES = ("import", "calibrate", "reconstruct", "model", "flatten", "cam", "cut")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a job's stale stages (frames -> cut), skipping the fresh ones")
    p.add_argument("job", metavar="JOB")
    p.add_argument("--until", choices=STAGE_NAMES, help="stop after this stage")
    p.add_argument("--from", dest="from_", choices=STAGE_NAMES, help="rerun from this stage on")
    p.add_argument("--force", action="append", default=[], choices=STAGE_NAMES, help="rerun this stage (repeatable)")
    p.add_argument("--cut", action="store_true", help="after a passed dry run, cut for real")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=run)


LOG_EVERY_S = 5.0   # s between progress lines when stderr is not a terminal


def run(args: argparse.Namespace) -> int:
    from cellctl.cell import open_job
    from cellctl.cell.report import write_report
    from cellctl.commands.job import format_status

    job = open_job(Path(args.job))
    tty = sys.stderr.isatty()

    last_line, kinds = 0.0, set()     # not a terminal (a log file): few progress lines

    def progress(ev) -> None:  # type: ignore[no-untyped-def]
        nonlocal last_line
        if args.quiet:
            return
        frac = f"{ev.fraction * 100:3.0f} % " if ev.fraction is not None else ""
        if ev.message in ("started", "fresh, skipped") or ev.message.startswith("done in"):
            if tty:
                print("\r\033[K", end="", file=sys.stderr)
            print(f"{ev.stage}: {ev.message}", file=sys.stderr, flush=True)
            last_line = 0.0
        elif tty:
            print(f"\r\033[K{ev.stage}: {frac}{ev.message[:100]}", end="", file=sys.stderr, flush=True)
        else:                       # the first line of each kind of step, then one every LOG_EVERY_S
            kind = (ev.stage, re.sub(r"\d+", "#", ev.message.split(":")[0]))
            if kind not in kinds or time.monotonic() - last_line >= LOG_EVERY_S:
                kinds.add(kind)
                print(f"{ev.stage}: {frac}{ev.message[:100]}", file=sys.stderr, flush=True)
                last_line = time.monotonic()

    try:
        job.run(until=args.until, from_=args.from_, force=args.force, cut=args.cut, progress=progress)
    finally:
        print(format_status(job.status()))
        try:
            print(f"report: {write_report(job)}")
        except (CellError, OSError, ValueError) as err:   # never hide the run's own outcome
            log.warning("report not written: %s", err)
    return 0
