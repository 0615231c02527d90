"""Does the host keep the Modbus cutter's ring fed? The CAM program of a real DXF (tests/data/modbus/
ez_forms.dxf, > 100 arcs) streamed through ``cellctl.job.runner.run_stream`` to the Modbus cutter
simulator on loopback TCP; the cutter's busy time (simulated s) against cellctl.motion's estimate for
the same program, and the planner's starvation count (times its ring ran dry while moving).

A ratio of 1.000 means the stream never slowed the cutter; above it, the ring ran dry on this machine
at this time scale (the host could not keep up). ``tests/modbus/test_mb_cam.py`` asserts only what does
not depend on the wall clock (never faster than the model; exactly the model when nothing starved).
Run: ``.venv/bin/python bench/modbus_cam_timing.py [--runs R] [--time-scale S ...]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cellctl.cli import main as cellctl_main  # noqa: E402
from cellctl.gcode import Interpreter  # noqa: E402
from cellctl.job.runner import StreamOptions, run_stream  # noqa: E402
from cellctl.machine.factory import open_backend  # noqa: E402
from cellctl.motion import estimate_time  # noqa: E402
from cellctl.profile import load_profile  # noqa: E402
from drivers.grbl.program import read_program  # noqa: E402
from simulators.modbus.server import ModbusCutterSimulator, SimConfig  # noqa: E402

DXF = ROOT / "tests" / "data" / "modbus" / "ez_forms.dxf"
TABLE = ROOT / "cellctl" / "profiles" / "modbus_table.toml"


def one_run(nc: Path, time_scale: float, estimate: float) -> dict[str, float]:
    machine = load_profile(TABLE)
    sim = ModbusCutterSimulator(SimConfig(tcp=("127.0.0.1", 0), time_scale=time_scale, machine=machine, tick=0.002))
    sim.start()
    try:
        t0 = time.monotonic()
        out = run_stream(nc, machine, StreamOptions(estimate=False), backend=open_backend(machine, url=sim.url))
        wall = time.monotonic() - t0
    finally:
        sim.stop()
    return {"busy_s": sim.cutter.busy_time, "ratio": sim.cutter.busy_time / estimate,
            "starvations": sim.cutter.planner.starvations, "wall_s": wall, "blocks": out.report["blocks_executed"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--time-scale", type=float, nargs="+", default=[50.0, 100.0, 200.0])
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        nc = Path(tmp) / "forms.nc"
        assert cellctl_main(["cam", str(DXF), "-o", str(nc), "--machine", str(TABLE), "--place", "lower-left"]) == 0
        machine = load_profile(TABLE)
        interp = Interpreter(position=(0.0, 0.0, 0.0), wcs={"G54": machine.work_origin})
        estimate = estimate_time([b for pl in read_program(nc) for b in interp.execute(pl.text, pl.source)],
                                 machine.kinematics)
        out: dict = {"program": str(DXF.name), "estimate_s": estimate, "load_average_before": os.getloadavg()[0],
                     "runs": {}}
        for scale in args.time_scale:           # side by side in one run: the ratios compare
            runs = [one_run(nc, scale, estimate) for _ in range(args.runs)]
            med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
            out["runs"][f"{scale:g}"] = {"median": med, "all": runs}
            print(f"time scale {scale:>5g}: busy/estimate {med['ratio']:.4f} (median of {args.runs}), starvations "
                  f"{med['starvations']:.0f}, wall {med['wall_s']:.2f} s, {med['blocks']:.0f} blocks")
        out["load_average_after"] = os.getloadavg()[0]
        print(f"load average {out['load_average_before']:.2f} -> {out['load_average_after']:.2f}")
    res = ROOT / "bench" / "results"
    res.mkdir(parents=True, exist_ok=True)
    (res / "modbus_cam_timing.json").write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
