"""Terminal UI latency: key press -> screen update while a stream and a bundle adjustment run at once.

The UI (headless Textual, 120x40) sits on its Cut screen over the GRBL simulator (a separate process,
time scale 1, 115200 baud pacing) that is streaming a long program through the UI's own worker, while a
bundle adjustment runs — ``--ba process``: ``cellctl ba`` on the shared BAL problem in a child process,
over and over (how the cell runs its stages); ``--ba thread``: the same solve in a thread of the UI's own
process (the worst case: it competes for the GIL). Both run at the priority the TUI gives its stage
workers (``cellctl.tui.app.lower_priority``: nice +10 for that thread and what it starts). Each trial presses ``j`` (the jog step, shown on the
Cut screen) and times from the key press to the first compositor update of the screen that shows the
new step. Also: how often the Cut screen re-rendered the machine snapshot while the load ran.
``--ba none`` measures an idle UI in the same run, the baseline the loaded figures are compared
with; ``process-same-priority`` the BA process without the lower priority, for the ratio. Targets (under load): median < 50 ms, p99 < 150 ms. Prints the figures and writes bench/results/tui_latency.json.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("CELLCTL_TUI_PICTURES", "halfcell")

from cellctl.fsio import atomic_write_text  # noqa: E402

BAL = Path("/work/shared/data/bal/problem-49-7776-pre.txt")
if not BAL.is_file():
    BAL = ROOT.parent / "shared/data/bal/problem-49-7776-pre.txt"
CELLCTL = [sys.executable, "-m", "cellctl.cli"]
SETTINGS = "$110=5000\n$111=5000\n$112=5000\n$120=500\n$121=500\n$122=500\n"


def program(path: Path, n: int) -> Path:
    lines = ["G21 G90 G94", "G1 F3000"] + [f"G1 X{-10 - (i % 2) * 150:.1f} Y{-10 - (i % 7) * 20:.1f}"
                                             for i in range(n)]
    path.write_text("\n".join(lines) + "\n")
    return path


def start_simulator(tmp: Path) -> tuple[subprocess.Popen[str], Path]:
    tty = tmp / "grbl.tty"
    (tmp / "settings.grbl").write_text(SETTINGS)
    proc = subprocess.Popen([*CELLCTL, "sim", "grbl", "--link", str(tty), "--time-scale", "1", "--baud", "115200",
                             "--settings", str(tmp / "settings.grbl")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    for _ in range(400):
        if tty.exists() or proc.poll() is not None:
            break
        time.sleep(0.05)
    if not tty.exists():
        raise SystemExit(f"GRBL simulator did not start: {proc.stderr.read() if proc.stderr else ''}")
    return proc, tty


class BundleAdjustments:
    """BA load until stopped: child processes (``cellctl ba``) or solves in a thread of this process."""

    def __init__(self, mode: str, nice: bool = True) -> None:
        self.mode, self.runs, self.nice = mode, 0, nice
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._proc: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        self._thread.start()

    def _loop(self) -> None:
        from cellctl.tui.app import lower_priority

        if self.nice:
            lower_priority()   # as the TUI runs its stage workers (and the processes they start)
        if self.mode == "thread":
            from cellctl.photogrammetry.bal import load_bal, solve_bal

            bal = load_bal(BAL)
        while not self._stop.is_set():
            if self.mode == "thread":
                solve_bal(bal)
            else:
                self._proc = subprocess.Popen([*CELLCTL, "ba", str(BAL)], stdout=subprocess.DEVNULL,
                                              stderr=subprocess.DEVNULL)
                self._proc.wait()
            self.runs += 1

    def stop(self) -> None:
        self._stop.set()
        if self._proc is not None and self._proc.poll() is None:
            self._proc.kill()
        self._thread.join(60)


async def measure(tty: Path, prog: Path, presses: int, ba: BundleAdjustments) -> dict[str, Any]:
    from cellctl.machine import MachineController
    from cellctl.machine.factory import open_backend
    from cellctl.profile import load_profile
    from cellctl.tui import CellApp
    from textual import events

    from cellctl.tui.screens.cut import CutScreen

    profile = load_profile()
    ctl = MachineController(open_backend(profile, url=str(tty)))
    app = CellApp(ctl, program=prog, profile=profile)
    paints: list[float] = []
    real_display = app._display

    def display(screen: Any, renderable: Any) -> None:   # the compositor's update of the screen
        if renderable is not None:
            paints.append(time.perf_counter())
        real_display(screen, renderable)

    app._display = display  # type: ignore[method-assign]
    ticks: list[float] = []
    latencies: list[float] = []
    async with app.run_test(size=(120, 40)) as pilot:
        t_end = time.monotonic() + 30
        while not (app.connected and ctl.snapshot().state == "Idle"):
            assert time.monotonic() < t_end, "no connection to the simulator"
            await pilot.pause(0.05)
        if ba.mode != "none":
            # the stream, through the UI's own worker (the dry-run gate is not what is measured here)
            app.start_work("cut", lambda p, c: app.ops._stream(prog, False, c), done=str)
            while ctl.snapshot().state != "Run":
                await pilot.pause(0.05)
            ba.start()
        await pilot.pause(2.0)                                  # let the BA get going
        screen = app.screen
        assert isinstance(screen, CutScreen)
        real_tick = screen.on_tick

        def tick(snap: Any) -> None:
            ticks.append(time.perf_counter())
            real_tick(snap)

        screen.on_tick = tick  # type: ignore[method-assign]
        jog = screen.query_one("#jog")
        t_load = time.perf_counter()
        for _ in range(presses):
            before = screen.jog_step
            paints.clear()
            t0 = time.perf_counter()
            app._driver.send_message(events.Key("j", "j"))   # as the terminal driver delivers a key press
            while screen.jog_step == before or f"{screen.jog_step:g} mm" not in str(jog.render()):
                await asyncio.sleep(0.0005)
            changed = time.perf_counter()
            while not [t for t in paints if t >= changed]:
                await asyncio.sleep(0.0005)
            latencies.append(([t for t in paints if t >= changed][0] - t0) * 1000.0)
            await asyncio.sleep(0.02 + 0.03 * (len(latencies) % 3))   # presses at an operator's pace
        load_s = time.perf_counter() - t_load
        streaming = ctl.snapshot().state
        ctl.stop().result(10)
        await pilot.pause(0.3)
        if ba.mode != "none":
            ba.stop()
        await pilot.press("q")
    lat = sorted(latencies)
    return {"presses": len(lat), "median_ms": statistics.median(lat),
            "p99_ms": lat[min(len(lat) - 1, int(round(0.99 * (len(lat) - 1))))], "max_ms": lat[-1],
            "mean_ms": statistics.fmean(lat), "cut_screen_refresh_hz": len(ticks) / load_s,
            "machine_state_at_end": streaming, "ba_runs_during": ba.runs, "seconds_under_load": load_s}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--presses", type=int, default=200)
    ap.add_argument("--ba", choices=("none", "process", "process-same-priority", "thread", "all"), default="all",
                    help="none: an idle UI (the baseline), no stream and no BA; process-same-priority: the BA "
                         "process at the UI's own priority (what lower_priority buys); all: each of these")
    ap.add_argument("--quick", action="store_true", help="40 presses")
    args = ap.parse_args()
    presses = 40 if args.quick else args.presses
    modes = ("none", "process", "process-same-priority", "thread") if args.ba == "all" else (args.ba,)
    out: dict[str, Any] = {"targets": {"median_ms": 50, "p99_ms": 150}, "load_before": os.getloadavg(),
                           "cpus": os.cpu_count(), "bal": str(BAL), "runs": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for mode in modes:
            sim, tty = start_simulator(Path(tmp))
            try:
                prog = program(Path(tmp) / "long.nc", 4000)
                ba = BundleAdjustments(mode.split("-")[0], nice=not mode.endswith("same-priority"))
                res = asyncio.run(measure(tty, prog, presses, ba))
            finally:
                sim.terminate()
                sim.wait(10)
                tty.unlink(missing_ok=True)
            res["load_after"] = os.getloadavg()
            out["runs"][mode] = res
            what = "idle (no stream, no BA)" if mode == "none" else f"stream + BA in a {mode}"
            print(f"{what:26}: key -> screen median {res['median_ms']:.1f} ms, p99 {res['p99_ms']:.1f} ms, "
                  f"max {res['max_ms']:.1f} ms over {res['presses']} presses; Cut screen refreshed "
                  f"{res['cut_screen_refresh_hz']:.1f} Hz; machine {res['machine_state_at_end']}; "
                  f"{res['ba_runs_during']} BA runs; load {res['load_after'][0]:.1f}")
    ok = all(r["median_ms"] < 50 and r["p99_ms"] < 150 for m, r in out["runs"].items()
             if m in ("process", "thread"))
    out["targets_met"] = ok
    results = ROOT / "bench" / "results"
    results.mkdir(parents=True, exist_ok=True)
    atomic_write_text(results / "tui_latency.json", json.dumps(out, indent=2) + "\n")
    print(f"targets (median < 50 ms, p99 < 150 ms): {'met' if ok else 'NOT met'}  -> bench/results/tui_latency.json")


if __name__ == "__main__":
    main()
