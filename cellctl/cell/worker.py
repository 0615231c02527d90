"""The child process that runs one stage: ``python -m cellctl.cell.worker JOB STAGE STAGING OPTIONS``.

Protocol on stdout, one JSON object a line: ``{"event": {fraction, message, data}}`` while it
works, then ``{"result": figures}`` or ``{"error": {type, message}}``. Everything the stage prints
goes to stderr (the stage's log). The worker dies with its parent (PR_SET_PDEATHSIG): a killed
``cellctl run`` leaves no orphan writing into the staging folder.
"""

from __future__ import annotations

import ctypes
import json
import logging
import os
import signal
import sys
import traceback
from pathlib import Path


def _die_with_parent(parent: int) -> None:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


def main(argv: list[str]) -> int:
    _die_with_parent(int(os.environ.get("CELLCTL_STAGE_PARENT", os.getppid())))
    chan = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)                                   # stage output -> the log, never the channel
    sys.stdout = os.fdopen(1, "w", buffering=1)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(levelname)s %(name)s: %(message)s")
    root, stage, staging, options = Path(argv[0]), argv[1], Path(argv[2]), json.loads(argv[3])

    def send(obj: dict) -> None:
        chan.write(json.dumps(obj, default=float) + "\n")
        chan.flush()

    from cellctl.errors import CellError

    try:
        from cellctl.cell.job import open_job
        from cellctl.cell.steps import StageContext, step
        from cellctl.progress import watch

        job = open_job(root)
        ctx = StageContext(job, stage, staging, options,
                           lambda f, m, d: send({"event": {"fraction": f, "message": m, "data": d}}))
        if stage == "cut":   # a cancelled cut stops the machine before the process ends
            signal.signal(signal.SIGTERM, lambda *_: ctx.cancel.set())
        with watch(lambda kind, data: _forward(ctx, kind, data)):
            figures = step(stage)(ctx)
        send({"result": figures})
        return 0
    except CellError as err:
        send({"error": {"type": type(err).__name__, "message": str(err)}})
        return 1
    except MemoryError:
        send({"error": {"type": "CellError", "message": "out of memory"}})
        return 1
    except Exception as err:  # noqa: BLE001 - one line for the operator, the traceback in the log
        traceback.print_exc()
        send({"error": {"type": "CellError", "message": f"internal error: {type(err).__name__}: {err} "
                                                         f"(traceback in {root / 'logs' / (stage + '.log')})"}})
        return 70


def _forward(ctx, kind: str, data: dict) -> None:  # type: ignore[no-untyped-def]
    """Flatten iterations and BA iterations as progress events of the stage."""
    if kind == "flatten":
        it, n = data.get("iteration", 0), max(1, int(data.get("max_iter", 1)))
        row = {"iteration": it, "distance_mean": data.get("dist_mean"), "distance_max": data.get("dist_max"),
               "angle_mean": data.get("angle_mean"), "angle_max": data.get("angle_max"), "total": data.get("total")}
        ctx.progress(min(1.0, it / n), f"iteration {it}: total {row['total']:.4f} %", **row)
    elif kind == "ba":
        it, n = data.get("ba_iteration", 0), max(1, int(data.get("max_iterations", 1)))
        ctx.progress(None, f"bundle adjustment iteration {it}: cost {data.get('cost', 0.0):.4g}",
                     ba_iteration=it, cost=data.get("cost"))


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
