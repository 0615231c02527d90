"""Link utilisation: 5,000 ~20-byte G1 lines at 115200 baud (byte pacing, time scale 1), check mode.

Character counting against send-response, side by side in one run, each repeated; figures are
medians. Utilisation = program bytes / streaming time / 11,520 B/s (115200 baud 8N1), streaming
time = first program byte written to the last ``ok`` (the whole job, with the ``$C`` check-mode
toggles and the reset that leaving it causes, is reported beside it). Target >= 95 %.
The firmware's own parse time is not modelled by the simulator here (line_time 0), so the figure
is what the sender and the wire allow.
"""

from __future__ import annotations

import argparse
import sys
import time

from grbl_common import WIRE_BPS_115200, median, open_controller, run_job, write

from simulators.grbl.testing import running_simulator


def program(n: int) -> list[str]:
    out = []
    for i in range(n):
        x, y = (i * 7) % 1000 / 10.0, (i * 13) % 1000 / 10.0
        out.append(f"G1X{x:05.1f}Y{y:05.1f}F1500")      # 19 characters + newline = 20 bytes
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--lines", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--switch-interval", type=float, default=0.0005,
                    help="Python thread switch interval, s (sender, reader and simulator share one process)")
    args = ap.parse_args()
    sys.setswitchinterval(args.switch_interval)
    prog = program(args.lines)
    payload = sum(len(p) + 1 for p in prog)
    results: dict[str, list[dict[str, float]]] = {"char_counting": [], "send_response": []}
    with running_simulator(time_scale=1.0, baud=115200) as sim:
        for rep in range(args.repeats):
            for mode in ("char_counting", "send_response"):
                ctl = open_controller(sim.path, send_response=(mode == "send_response"))
                try:
                    snap, wall = run_job(ctl, prog, check=True)
                finally:
                    ctl.close()
                assert snap.job == "finished" and not snap.errors, snap.message
                m = ctl.backend
                streaming = m.stream_t1 - m.stream_t0          # first program byte -> last ok, s
                lps = args.lines / streaming
                bps = payload / streaming
                results[mode].append({"streaming_s": streaming, "job_s": wall, "lines_per_s": lps,
                                      "bytes_per_s": bps, "utilisation_pct": 100.0 * bps / WIRE_BPS_115200,
                                      "job_utilisation_pct": 100.0 * payload / wall / WIRE_BPS_115200})
                print(f"run {rep + 1} {mode:14s} {streaming:6.2f} s  {lps:6.1f} lines/s  {bps:7.0f} B/s  "
                      f"{100.0 * bps / WIRE_BPS_115200:5.1f} % of the wire  (whole job incl. $C toggles "
                      f"{wall:5.2f} s: {100.0 * payload / wall / WIRE_BPS_115200:5.1f} %)")
                time.sleep(0.5)
    summary = {mode: {k: median([r[k] for r in runs]) for k in runs[0]} for mode, runs in results.items()}
    print(f"\nmedian of {args.repeats}: {args.lines} lines, {payload} bytes ({payload / args.lines:.1f} B/line)")
    for mode, s in summary.items():
        print(f"  {mode:14s} {s['lines_per_s']:6.1f} lines/s  {s['bytes_per_s']:7.0f} B/s  "
              f"{s['utilisation_pct']:5.1f} % of 11,520 B/s")
    cc = summary["char_counting"]["utilisation_pct"]
    print(f"target >= 95 %: {'met' if cc >= 95 else 'NOT met'} ({cc:.1f} %)")
    write("grbl_link_utilisation", {"lines": args.lines, "bytes": payload, "repeats": args.repeats,
                                    "wire_bytes_per_s": WIRE_BPS_115200, "median": summary, "runs": results,
                                    "target_pct": 95.0, "met": cc >= 95.0})


if __name__ == "__main__":
    main()
