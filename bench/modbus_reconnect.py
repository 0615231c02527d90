"""Reconnect time after a dropped TCP connection to the Modbus cutter simulator.

Two figures, medians over ``--runs``: (1) idle link: the simulator closes the connection, the next
status read notices, reconnects and answers — time from the drop to that answer; (2) mid-stream:
the simulator drops the connection after block K of a job; time from the drop to the next block the
controller accepts, and the check that the job still executes every block exactly once.
Run: ``.venv/bin/python bench/modbus_reconnect.py [--runs R]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cellctl.modbus_profiles import MotionBlock, load_regmap  # noqa: E402
from drivers.modbus.link import ModbusLink  # noqa: E402
from drivers.modbus.streamer import ModbusStreamer  # noqa: E402
from simulators.modbus.server import ModbusCutterSimulator, SimConfig  # noqa: E402


def idle_reconnect(sim: ModbusCutterSimulator, link: ModbusLink, rmap) -> float:
    lo, n = rmap.status_span()
    link.read(lo, n)
    assert sim.drop_connections() >= 1
    t0 = time.perf_counter()
    link.read(lo, n)                      # LinkLost inside, then reconnect with backoff and retry
    return time.perf_counter() - t0


def stream_reconnect(rmap, k: int = 60, n: int = 200) -> tuple[float, bool]:
    with ModbusCutterSimulator(SimConfig(tcp=("127.0.0.1", 0), time_scale=500.0)) as sim:
        drop_t: list[float] = []
        accept_t: list[float] = []
        sim.faults.drop_after_blocks = k
        orig = sim.drop_connections

        def timed_drop() -> int:
            drop_t.append(time.perf_counter())
            return orig()

        sim.drop_connections = timed_drop  # type: ignore[method-assign]
        blocks = [MotionBlock("line", -1.0 - 0.1 * (i % 2), -1.0 - 0.1 * i, 0.0, 3000.0, line=i + 1) for i in range(n)]
        link = ModbusLink(sim.url)
        s = ModbusStreamer(link, rmap, blocks)
        s.open_job(s.begin(job_id=2))
        watch = threading.Event()

        def watcher() -> None:    # the first accepted block after the drop
            while not watch.is_set():
                if drop_t and sim.cutter.accepted > k + rmap.blocks_per_write and not accept_t:
                    accept_t.append(time.perf_counter())
                time.sleep(0.0002)

        th = threading.Thread(target=watcher, daemon=True)
        th.start()
        while s.step() is None:
            pass
        watch.set()
        th.join(1)
        link.close()
        ok = [r["line"] for r in sim.executed] == list(range(1, n + 1))
        return (accept_t[0] - drop_t[0]) if drop_t and accept_t else float("nan"), ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=15)
    args = ap.parse_args()
    rmap = load_regmap()
    with ModbusCutterSimulator(SimConfig(tcp=("127.0.0.1", 0))) as sim:
        link = ModbusLink(sim.url)
        idle = [idle_reconnect(sim, link, rmap) for _ in range(args.runs)]
        link.close()
    streams = [stream_reconnect(rmap) for _ in range(max(3, args.runs // 3))]
    out = {"runs": args.runs, "load_average": os.getloadavg()[0],
           "idle_reconnect_ms": {"median": round(1e3 * statistics.median(idle), 2), "max": round(1e3 * max(idle), 2),
                                 "all": [round(1e3 * x, 2) for x in idle]},
           "mid_stream_drop_to_next_accepted_ms": {"median": round(1e3 * statistics.median(t for t, _ in streams), 2),
                                                   "all": [round(1e3 * t, 2) for t, _ in streams]},
           "mid_stream_every_block_once": all(ok for _, ok in streams)}
    print(f"idle link: drop -> answered again: median {out['idle_reconnect_ms']['median']:.1f} ms "
          f"(max {out['idle_reconnect_ms']['max']:.1f} ms, {args.runs} runs)")
    print(f"mid-stream: drop -> next block accepted: median {out['mid_stream_drop_to_next_accepted_ms']['median']:.1f} ms;"
          f" every block executed once: {out['mid_stream_every_block_once']}")
    res = ROOT / "bench" / "results"
    res.mkdir(parents=True, exist_ok=True)
    (res / "modbus_reconnect.json").write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
