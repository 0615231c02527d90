"""Shared set-up for the GRBL benchmarks (not a benchmark itself): run a job through the real
MachineController against the simulator on a pty, and write results JSON."""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cellctl.machine import JOB_ENDED, Job, MachineController, MachineSnapshot  # noqa: E402
from cellctl.machine.grbl import GrblMachine  # noqa: E402
from drivers.grbl.program import clean_program  # noqa: E402

RESULTS = ROOT / "bench" / "results"
WIRE_BPS_115200 = 11520.0     # 8N1: 10 bits a byte


def run_job(ctl: MachineController, lines: list[str], check: bool = False, timeout: float = 600.0
            ) -> tuple[MachineSnapshot, float]:
    """Stream ``lines``; returns the final snapshot and wall seconds from start to the end of the job."""
    job = Job(lines=clean_program(lines), total=len(lines), check=check)
    t0 = time.perf_counter()
    ctl.start(job).result(30)
    snap = ctl.wait(lambda s: s.job in JOB_ENDED, timeout)
    return snap, time.perf_counter() - t0


def open_controller(port: str, **kw: Any) -> MachineController:
    ctl = MachineController(GrblMachine(port, **kw))
    ctl.open()
    return ctl


def median(values: list[float]) -> float:
    return statistics.median(values)


def write(name: str, data: dict[str, Any]) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    print(f"-> {path.relative_to(ROOT)}")
    return path


if __name__ == "__main__":
    print("grbl_common.py is the shared helper of the GRBL benchmarks; run grbl_link_utilisation.py, "
          "grbl_starvation.py, grbl_memory.py or grbl_hold_latency.py")
