"""Memory: stream a 1,000,000-line program from disk through a real `cellctl stream` process
(pre-flight, journal on) and record its peak RSS (target < 150 MB).

Check mode keeps the simulated machine from having to move a million segments (the sender does
exactly the same work: every line read, cleaned, counted, sent, acknowledged and journalled); the
simulator runs in this process, so its memory is not counted. Peak RSS of the child comes from
``getrusage(RUSAGE_CHILDREN).ru_maxrss``, cross-checked by sampling with psutil.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from grbl_common import ROOT, write

from simulators.grbl.testing import running_simulator


def make_program(path: Path, n: int) -> int:
    with path.open("w") as fh:
        fh.write("G21G90G94\nG10L2P1X-190Y-190Z-10\nG1Z-1F3000\n")
        for i in range(n - 3):
            fh.write(f"G1X{(i % 1000) * 0.1:.3f}Y{(i // 1000 % 1000) * 0.1:.3f}\n")
    return path.stat().st_size


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--lines", type=int, default=1_000_000)
    ap.add_argument("--rx-size", type=int, default=1024, help="RX buffer (simulated grblHAL-size buffer: faster)")
    args = ap.parse_args()
    import psutil

    with tempfile.TemporaryDirectory() as tmp:
        prog = Path(tmp) / "million.nc"
        size = make_program(prog, args.lines)
        print(f"program: {args.lines} lines, {size / 1e6:.1f} MB on disk")
        with running_simulator(time_scale=1000.0, rx_buffer=args.rx_size) as sim:
            env = dict(os.environ, PYTHONPATH=str(ROOT))
            t0 = time.perf_counter()
            child = subprocess.Popen([sys.executable, "-m", "cellctl.cli", "stream", str(prog), "--port", sim.path,
                                      "--check", "--no-estimate", "--rx-size", str(args.rx_size), "--journal",
                                      str(Path(tmp) / "journal"), "--report", str(Path(tmp) / "report.json"),
                                      "--quiet"], env=env, cwd=ROOT, stderr=subprocess.PIPE, text=True)
            proc = psutil.Process(child.pid)
            sampled = 0
            samples: list[tuple[float, int]] = []
            while child.poll() is None:
                try:
                    rss = proc.memory_info().rss
                except psutil.Error:
                    break
                sampled = max(sampled, rss)
                samples.append((time.perf_counter() - t0, rss))
                time.sleep(0.5)
            err = child.stderr.read() if child.stderr else ""
            wall = time.perf_counter() - t0
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024
        import json
        if not (Path(tmp) / "report.json").exists():
            raise SystemExit(f"cellctl stream failed (exit {child.returncode}) without a report:\n{err[-2000:]}")
        rep = json.loads((Path(tmp) / "report.json").read_text())
        journal_mb = (Path(tmp) / "journal" / "journal.log").stat().st_size / 1e6
    ok = child.returncode == 0 and rep["lines_acked"] == args.lines
    early = [r for t, r in samples if t > 5][:1]
    print(f"stream: exit {child.returncode}, {rep['lines_acked']} lines acknowledged in {wall:.1f} s "
          f"({rep['mean_lines_per_s']:.0f} lines/s while streaming), journal {journal_mb:.1f} MB on disk")
    print(f"peak RSS {peak / 2**20:.1f} MiB (getrusage), {sampled / 2**20:.1f} MiB (sampled); "
          f"RSS after 5 s {early[0] / 2**20 if early else float('nan'):.1f} MiB -> end {samples[-1][1] / 2**20:.1f} MiB")
    print(f"target < 150 MB: {'met' if ok and peak < 150e6 else 'NOT met'}")
    if not ok:
        print(err[-2000:])
    write("grbl_memory", {"lines": args.lines, "program_bytes": size, "exit": child.returncode,
                          "lines_acked": rep["lines_acked"], "wall_s": wall, "peak_rss_bytes": peak,
                          "peak_rss_sampled_bytes": sampled, "journal_bytes": journal_mb * 1e6,
                          "rss_samples": samples[::max(1, len(samples) // 50)], "target_bytes": 150e6,
                          "met": ok and peak < 150e6})


if __name__ == "__main__":
    main()
