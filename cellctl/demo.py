"""``make demo``: the capture-to-cut job on the simulators' data.

``cellctl job new OUT/job --sim sculpture`` then ``cellctl run OUT/job --cut`` against the GRBL
simulator on a pty (dry run in check mode, then the cut), and a second job (``--sim cylinder``) cut
on the Modbus cutter simulator (12 views at the default 3072x2048 px); each prints its stage table and where
its report is, and each cut's executed-block log is compared with the program. ``--chain`` runs the per-command chain
instead (each stage its own ``cellctl`` command, :mod:`cellctl.demo_steps`). A stage that fails
stops the demo with its one-line error and a non-zero exit.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from cellctl.cli import command_modules
from cellctl.demo_kit import cellctl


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


def chain(out: Path) -> int:
    """The per-command chain: every stage its own command, in order."""
    from cellctl.demo_steps import STEPS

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


def job_demo(out: Path, scene: str = "sculpture", second: str = "cylinder") -> int:
    """Two jobs: one cut on the GRBL simulator, one on the Modbus cutter simulator."""
    from cellctl.demo_steps import MODBUS_TABLE, TABLE, compare, grbl_simulator, modbus_simulator

    job = out / "job"
    print(f"== job on the GRBL simulator ({scene})", flush=True)
    cellctl("job", "new", str(job), "--sim", scene, "--machine", TABLE)
    with grbl_simulator(out) as (tty, log, origin):
        cellctl("job", "set", str(job), "cut.port", str(tty))
        cellctl("job", "set", str(job), "cut.executed_log", str(log))
        cellctl("run", str(job), "--cut", "--quiet", timeout=3600)
    compare(job / "cut" / "executed.jsonl", job / "cam" / "pattern.nc", origin, start=origin)
    job2 = out / "modbus-job"
    print(f"== job on the Modbus cutter simulator ({second})", flush=True)
    # the second job is about the other machine: a lighter capture (12 views at 1536 x 1024 px; its
    # edge targets 5 mm inside the rim, twice their radius there, still measure the outline)
    cellctl("job", "new", str(job2), "--sim", second, "--machine", MODBUS_TABLE, "--grab", "12",
            "--resolution", "1536x1024")
    with modbus_simulator(out) as (url, log, origin):
        cellctl("job", "set", str(job2), "cut.port", url)
        cellctl("job", "set", str(job2), "cut.executed_log", str(log))
        cellctl("run", str(job2), "--cut", "--quiet", timeout=3600)
    compare(job2 / "cut" / "executed.jsonl", job2 / "cam" / "pattern.nc", origin, start=(0.0, 0.0, 0.0))
    print(f"demo: reports {job / 'report.html'} and {job2 / 'report.html'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="demo-out", help="folder for every artefact (recreated)")
    parser.add_argument("--chain", action="store_true", help="the per-command chain instead of the job")
    args = parser.parse_args(argv)
    out = Path(args.out)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    return chain(out) if args.chain else job_demo(out)


if __name__ == "__main__":
    sys.exit(main())
