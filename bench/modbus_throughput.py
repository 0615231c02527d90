"""Blocks per second streamed to the Modbus cutter simulator: TCP loopback, and RTU at 115200 baud with
byte pacing, against the RTU frame-time limit computed from the frame sizes.

The limit: every request and reply the stream needed (FC16 block writes, FC03 status reads, FC06
commands) costs its bytes at 10 bits a byte (8N1) plus the Modbus inter-frame silence t3.5 (1.75 ms
above 19200 baud, Modbus over Serial Line 2.5.1.1); the line can carry no more blocks per second than
``blocks / sum(frame times)``. The simulated line (``simulators.modbus.line``) delivers bytes at the
baud rate, is half-duplex and holds each frame until t3.5 after the previous one, so the ratio
measured/limit is what the software turnaround (server, client, scheduling) costs beyond the silences. The simulator runs at a large time scale so execution is
never the bottleneck. Run: ``.venv/bin/python bench/modbus_throughput.py [--blocks N] [--runs R]``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cellctl.modbus_profiles import MotionBlock, load_regmap  # noqa: E402
from drivers.modbus.link import ModbusLink  # noqa: E402
from drivers.modbus.streamer import ModbusStreamer  # noqa: E402

BAUD = 115200


def frame_bytes_fc16(regs: int) -> tuple[int, int]:
    """(request, reply) bytes of an RTU FC16 write of ``regs`` registers: id fc addr count n data crc."""
    return 1 + 1 + 2 + 2 + 1 + 2 * regs + 2, 1 + 1 + 2 + 2 + 2


def frame_bytes_fc03(regs: int) -> tuple[int, int]:
    return 1 + 1 + 2 + 2 + 2, 1 + 1 + 1 + 2 * regs + 2


def frame_bytes_fc06() -> tuple[int, int]:
    return 8, 8


def t35(baud: int) -> float:
    """Inter-frame silence, s: 3.5 characters, fixed at 1.75 ms above 19200 baud."""
    return 1.75e-3 if baud > 19200 else 3.5 * 11 / baud


def line_time(baud: int, frames: list[tuple[int, int]]) -> float:
    """Seconds the frames occupy a half-duplex line (10 bits a byte, a silence after each frame)."""
    return sum((req + rep) * 10 / baud + 2 * t35(baud) for req, rep in frames)


def blocks(n: int) -> list[MotionBlock]:
    """Short moves (0.05 mm) at 6000 mm/min: quick to execute at a large time scale."""
    return [MotionBlock("line", -1.0 - 0.05 * (k % 2), -1.0 - 0.05 * (k % 3), 0.0, 6000.0, line=k + 1)
            for k in range(n)]


def run_once(mode: str, n: int, tmp: Path) -> dict:
    rmap = load_regmap()
    where = ["--tcp", "127.0.0.1:0"] if mode == "tcp" else ["--rtu", str(tmp / "bench-rtu"), "--baud", str(BAUD)]
    # the controller is another process, as on a real cell (and so does not share this one's GIL)
    sim = subprocess.Popen([sys.executable, "-m", "cellctl.cli", "sim", "modbus", *where, "--time-scale", "200"],
                           cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert sim.stdout is not None
        url = sim.stdout.readline().strip()
        if not url:
            raise RuntimeError("the Modbus simulator did not start")
        link = ModbusLink(url)
        s = ModbusStreamer(link, rmap, blocks(n), poll=0.0)
        origin = s.begin(job_id=1)
        s.open_job(origin)
        frames: list[tuple[int, int]] = []     # every request the timed part made, as RTU frame sizes
        write, read = link.write, link.read

        def counted_write(address: int, values: list[int], device_id: int | None = None) -> None:
            frames.append(frame_bytes_fc16(len(values)) if len(values) > 1 else frame_bytes_fc06())
            write(address, values, device_id)

        def counted_read(address: int, count: int, function: int = 3, device_id: int | None = None) -> list[int]:
            frames.append(frame_bytes_fc03(count))
            return read(address, count, function, device_id)

        link.write, link.read = counted_write, counted_read  # type: ignore[method-assign]
        t0 = time.perf_counter()
        while s.next_i < n:        # until every block is accepted into the ring
            s.step()
        dt = time.perf_counter() - t0
        retries = link.counters.timeouts + link.counters.busy
        link.close()
    finally:
        sim.send_signal(signal.SIGTERM)
        sim.wait(20)
    limit = n / line_time(BAUD, frames)
    return {"blocks_per_s": n / dt, "seconds": dt, "writes": sum(1 for f in frames if f[0] > 8),
            "status_reads": sum(1 for f in frames if f[0] == 8 and f[1] > 8), "retries": retries,
            "line_busy_s": line_time(BAUD, frames), "limit_blocks_per_s": limit if mode == "rtu" else None}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--blocks", type=int, default=600)
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    out: dict = {"blocks": args.blocks, "runs": args.runs, "baud": BAUD, "cpus": os.cpu_count(),
                 "load_average_before": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory() as d:
        for mode in ("tcp", "rtu"):
            runs = [run_once(mode, args.blocks, Path(d)) for _ in range(args.runs)]
            med = statistics.median(r["blocks_per_s"] for r in runs)
            out[mode] = {"median_blocks_per_s": round(med, 1), "runs": runs}
            if mode == "rtu":
                lim = statistics.median(r["limit_blocks_per_s"] for r in runs)
                out[mode]["limit_blocks_per_s"] = round(lim, 1)
                out[mode]["ratio_to_limit"] = round(med / lim, 3)
                pure = load_regmap()
                req, rep = frame_bytes_fc16(pure.blocks_per_write * pure.stride)
                out[mode]["writes_only_limit_blocks_per_s"] = round(
                    pure.blocks_per_write / line_time(BAUD, [(req, rep)]), 1)
    out["load_average_after"] = os.getloadavg()[0]
    print(f"load average {out['load_average_before']:.1f} -> {out['load_average_after']:.1f} on {os.cpu_count()} CPUs "
          "(scheduling delays on a loaded machine cost RTU turnaround time)")
    print(f"TCP loopback: {out['tcp']['median_blocks_per_s']:.0f} blocks/s (median of {args.runs}, "
          f"{args.blocks} blocks each)")
    r = out["rtu"]
    print(f"RTU 115200 baud, byte pacing: {r['median_blocks_per_s']:.1f} blocks/s; frame-time limit "
          f"{r['limit_blocks_per_s']:.1f} blocks/s -> {100 * r['ratio_to_limit']:.1f} % of the limit "
          f"(writes-only limit {r['writes_only_limit_blocks_per_s']:.1f} blocks/s)")
    res = ROOT / "bench" / "results"
    res.mkdir(parents=True, exist_ok=True)
    (res / "modbus_throughput.json").write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
