"""``make demo``: run every stage that exists, chained, on the simulators' data.

capture (synthetic camera) -> calibrate -> reconstruct -> flatten -> CAM -> stream to the
GRBL simulator (and to the Modbus cutter simulator), printing what each stage produced.
A stage whose command is not part of this build is reported as absent, never faked;
a stage that fails stops the demo with its one-line error and a non-zero exit.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from cellctl.cli import command_modules
from cellctl.demo_steps import STEPS


def available() -> set[str]:
    return set(command_modules()) | set(command_modules("sim_"))


def summarise(path: Path) -> str:
    if path.suffix == ".json" and path.exists():
        data = json.loads(path.read_text())
        keys = list(data)[:8] if isinstance(data, dict) else []
        return f"{path} ({', '.join(keys)})"
    if path.is_dir():
        return f"{path}/ ({sum(1 for _ in path.rglob('*'))} files)"
    return f"{path} ({path.stat().st_size} bytes)" if path.exists() else f"{path} (missing!)"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="demo-out", help="folder for every artefact (recreated)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)

    have = available()
    ran = 0
    for step in STEPS:
        missing = [n for n in step.needs if n not in have]
        print(f"== {step.name}", flush=True)
        if missing:
            print(f"  (not in this build: cellctl {' / '.join(missing)})")
            continue
        step.run(out)
        for p in step.outputs(out):
            print(f"  -> {summarise(p)}")
        ran += 1
    print(f"demo: {ran} stage(s) ran; artefacts in {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
