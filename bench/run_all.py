"""``make bench``: run every benchmark in this folder, one after another, and summarise.

Each benchmark prints its own figures and writes ``bench/results/<name>.json``. They run in
sequence (never side by side) so that one does not slow another; ``--only a,b`` picks some,
``--quick`` skips the multi-minute ones (full-resolution rendering and reconstruction).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
HELPERS = {"grbl_common", "run_all"}
SLOW = {"recon_scene", "capture_render", "cam_large"}


def benchmarks() -> list[str]:
    return sorted(p.stem for p in HERE.glob("*.py") if p.stem not in HELPERS)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", help="comma-separated benchmark names (default: all)")
    ap.add_argument("--quick", action="store_true", help="skip the multi-minute benchmarks")
    args = ap.parse_args(argv)
    names = benchmarks()
    if args.only:
        wanted = args.only.split(",")
        unknown = sorted(set(wanted) - set(names))
        if unknown:
            print(f"run_all: unknown benchmark(s): {', '.join(unknown)}; have {', '.join(names)}", file=sys.stderr)
            return 2
        names = [n for n in names if n in wanted]
    if args.quick:
        names = [n for n in names if n not in SLOW]
    failed = []
    summary = []
    for name in names:
        print(f"=== {name}", flush=True)
        t0 = time.monotonic()
        rc = subprocess.call([sys.executable, str(HERE / f"{name}.py")], cwd=HERE.parent)
        dt = time.monotonic() - t0
        summary.append((name, rc, dt))
        if rc:
            failed.append(name)
    print("=== summary")
    for name, rc, dt in summary:
        print(f"{name:28s} {'ok' if rc == 0 else f'exit {rc}':8s} {dt:7.1f} s   results: bench/results/")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
