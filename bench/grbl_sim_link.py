"""Benchmark the Grbl simulator's link: is the simulator ever the bottleneck of a streamer?

Streams 5,000 short G1 lines (~20 bytes) in $C check mode with a character-counting
sender (128-byte window) over a real pty, unpaced and at 115200 baud pacing, and
measures the feed-hold latency ('!' sent -> a status report saying Hold) at time
scale 1. Prints figures and writes bench/results/grbl_sim_link.json.

Run: .venv/bin/python bench/grbl_sim_link.py
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from simulators.grbl.testing import GrblClient, running_simulator  # noqa: E402

N_LINES = 5000
RX = 128


def program(n: int) -> list[str]:
    """Short G1 lines of 19-20 characters, all inside the default envelope."""
    return [f"G1X-{10 + (i % 90)}.{i % 10}Y-{20 + (i % 50)}F3000" for i in range(n)]


def stream(c: GrblClient, lines: list[str]) -> tuple[float, int, int]:
    """Character counting; returns (seconds, bytes sent, error replies)."""
    window: list[int] = []
    i = acked = errors = 0
    sent_bytes = 0
    t0 = time.perf_counter()
    while acked < len(lines):
        while i < len(lines) and sum(window) + len(lines[i]) + 1 <= RX:
            data = lines[i] + "\n"
            c.write(data)
            window.append(len(data))
            sent_bytes += len(data)
            i += 1
        r = c.readline(30)
        if r is None:
            raise RuntimeError(f"stalled at {acked} acks")
        if r == "ok" or r.startswith("error:"):
            errors += r != "ok"
            window.pop(0)
            acked += 1
    return time.perf_counter() - t0, sent_bytes, errors


def check_mode_run(baud: int | None) -> dict[str, float]:
    lines = program(N_LINES)
    with running_simulator(time_scale=1.0, baud=baud) as sim:
        c = GrblClient(sim.path)
        assert c.command("$C")[-1] == "ok"
        secs, nbytes, errors = stream(c, lines)
        c.close()
    out = {"seconds": secs, "lines_per_s": len(lines) / secs, "bytes_per_s": nbytes / secs, "errors": errors}
    if baud:
        out["wire_utilisation_pct"] = 100.0 * out["bytes_per_s"] / (baud / 10.0)
    return out


def hold_latency(trials: int = 7) -> dict[str, float]:
    """'!' written -> first status report showing Hold, at time scale 1 (wall ms)."""
    samples: list[float] = []
    with running_simulator(time_scale=1.0) as sim:
        c = GrblClient(sim.path)
        for _ in range(trials):
            assert c.command("G91 G1 X-5 F600")[-1] == "ok"
            while not c.status().startswith("<Run"):
                time.sleep(0.005)
            time.sleep(0.1)
            t0 = time.perf_counter()
            c.write(b"!")
            while True:
                r = c.status()
                if r.startswith("<Hold"):
                    samples.append((time.perf_counter() - t0) * 1000.0)
                    break
            c.write(b"\x18")
            c.wait_for(lambda s: s.startswith("[MSG:'$H'"))
            assert c.command("$X")[-1] == "ok"
        c.close()
    return {"median_ms": statistics.median(samples), "max_ms": max(samples), "trials": trials}


def main() -> int:
    unpaced = check_mode_run(None)
    paced = check_mode_run(115200)
    latency = hold_latency()
    result = {"lines": N_LINES, "check_mode_unpaced": unpaced, "check_mode_115200": paced,
              "feed_hold_latency": latency}
    print(f"check mode, unpaced : {unpaced['lines_per_s']:8.0f} lines/s  {unpaced['bytes_per_s']:8.0f} B/s  "
          f"errors {unpaced['errors']}")
    print(f"check mode, 115200  : {paced['lines_per_s']:8.0f} lines/s  {paced['bytes_per_s']:8.0f} B/s  "
          f"= {paced['wire_utilisation_pct']:.1f} % of 11520 B/s  errors {paced['errors']}")
    print(f"feed hold -> Hold   : median {latency['median_ms']:.1f} ms, max {latency['max_ms']:.1f} ms "
          f"({latency['trials']} trials, time scale 1)")
    out = ROOT / "bench" / "results" / "grbl_sim_link.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
