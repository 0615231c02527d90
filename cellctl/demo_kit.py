"""What the demo's steps are made of: a :class:`Step` and the ``cellctl`` subprocess runner (shared by
:mod:`cellctl.demo` and :mod:`cellctl.demo_steps`, which import it, not each other)."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

PY = sys.executable


@dataclass
class Step:
    """One demo stage: the CLI module it needs, how to run it, what it leaves behind."""

    name: str
    needs: tuple[str, ...]
    run: Callable[[Path], list[str]]
    outputs: Callable[[Path], list[Path]] = field(default=lambda out: [])


def cellctl(*args: str, timeout: float = 900) -> subprocess.CompletedProcess[str]:
    """Run ``cellctl ARGS`` in a subprocess; raise SystemExit with its error line on failure."""
    cmd = [PY, "-m", "cellctl.cli", *args]
    print("  $ cellctl " + " ".join(args), flush=True)
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    dt = time.monotonic() - t0
    for line in proc.stdout.strip().splitlines()[-14:]:  # a job's stage table fits
        print("    " + line)
    if proc.returncode != 0:
        err = proc.stderr.strip().splitlines()
        print("    " + (err[-1] if err else f"exit status {proc.returncode}"), file=sys.stderr)
        raise SystemExit(proc.returncode)
    print(f"    ({dt:.1f} s)")
    return proc


__all__ = ["PY", "Step", "cellctl"]
