"""The per-command chain (``python -m cellctl.demo --chain``): each stage its own ``cellctl`` command, in order;
and the simulators both demos cut on (see :mod:`cellctl.demo`)."""

from __future__ import annotations

import contextlib
import json
import signal
import subprocess
import time
from collections.abc import Iterator
from importlib import resources
from pathlib import Path

from cellctl.demo_kit import PY, Step, cellctl

PROFILES = resources.files("cellctl.profiles")
TABLE = str(PROFILES.joinpath("knife-table.toml"))          # the demo's 1300 x 900 knife table
TABLE_SETTINGS = str(PROFILES.joinpath("knife-table.grbl"))  # the same table as Grbl $ settings
MODBUS_TABLE = str(PROFILES.joinpath("modbus_table.toml"))   # a 1500 x 1500 table behind a Modbus controller


def _capture(out: Path) -> list[str]:
    cellctl("sim", "camera", "--scene", "saddle", "--views", "12", "--seed", "1", "-o", str(out / "frames"))
    return []


def _calibrate(out: Path) -> list[str]:
    cellctl("calibrate", str(out / "frames" / "calibration"), "-o", str(out / "camera.json"), "--pattern", "charuco")
    return []


def _reconstruct(out: Path) -> list[str]:
    cellctl("reconstruct", str(out / "frames"), "--camera", str(out / "camera.json"), "-o", str(out / "model"))
    return []


def _flatten(out: Path) -> list[str]:
    cellctl("flatten", str(out / "model"), "-o", str(out / "pattern.dxf"), "--report", str(out / "flatten.json"),
            "--map", str(out / "distortion.png"), "--flat-mesh", str(out / "flat.obj"))
    return []


def _cam(out: Path) -> list[str]:
    cellctl("cam", str(out / "pattern.dxf"), "-o", str(out / "pattern.nc"), "--machine", TABLE, "--layers", "CUT",
            "--preview", str(out / "pattern.svg"), "--report", str(out / "cam.json"))
    return []


Vec3 = tuple[float, float, float]


def _expected_ends(program: Path, wco: Vec3, start: Vec3) -> list[Vec3]:
    """Machine-coordinate end points of the program's motion blocks (the ground truth to compare)."""
    from cellctl.gcode import Interpreter, clean_line

    interp = Interpreter(position=start, wcs={"G54": wco})
    ends = []
    for number, raw in enumerate(program.read_text().splitlines(), 1):
        line = clean_line(raw)
        if line:
            ends += [b.end for b in interp.execute(line, number)
                     if b.kind in ("rapid", "line", "arc")]
    return ends


@contextlib.contextmanager
def grbl_simulator(out: Path) -> Iterator[tuple[Path, Path, Vec3]]:
    """The GRBL simulator on a pty as a separate process, jogged to the work origin and zeroed as an
    operator would; yields (tty, executed-block log, work origin in machine mm)."""
    tty, log = out / "grbl.tty", out / "grbl-executed.jsonl"
    sim = subprocess.Popen([PY, "-m", "cellctl.cli", "sim", "grbl", "--link", str(tty), "--time-scale", "20",
                            "--settings", TABLE_SETTINGS, "--executed-log", str(log)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    print(f"  GRBL simulator (pid {sim.pid}) on {tty}, 20x real time, settings {Path(TABLE_SETTINGS).name}")
    try:
        for _ in range(200):
            if tty.exists() or sim.poll() is not None:
                break
            time.sleep(0.05)
        if not tty.exists():
            raise SystemExit(f"demo: the GRBL simulator did not start: {sim.stderr.read() if sim.stderr else ''}")
        from cellctl.profile import load_profile

        origin = load_profile(TABLE).work_origin  # where the operator puts the sheet's corner
        cellctl("machine", "jog", "--port", str(tty), "--machine", TABLE, "-x", str(origin[0]), "-y", str(origin[1]),
                "-z", str(origin[2]), "--feed", "12000")
        cellctl("machine", "zero", "--port", str(tty), "--machine", TABLE)
        yield tty, log, origin
    finally:
        sim.send_signal(signal.SIGINT)
        sim.wait(timeout=10)


@contextlib.contextmanager
def modbus_simulator(out: Path) -> Iterator[tuple[str, Path, Vec3]]:
    """The Modbus cutter simulator (a real pymodbus server on 127.0.0.1); yields (url, executed-block
    log, work origin in machine mm — the cutter powers up at machine zero and applies it itself)."""
    log = out / "modbus-executed.jsonl"
    sim = subprocess.Popen([PY, "-m", "cellctl.cli", "sim", "modbus", "--tcp", "127.0.0.1:0", "--machine",
                            MODBUS_TABLE, "--time-scale", "20", "--executed-log", str(log)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = sim.stdout.readline().strip() if sim.stdout else ""
        if not url.startswith("tcp://"):
            raise SystemExit(f"demo: the Modbus simulator did not start: {url} {sim.stderr.read() if sim.stderr else ''}")
        print(f"  Modbus cutter simulator (pid {sim.pid}) at {url}, 20x real time")
        from cellctl.profile import load_profile

        yield url, log, load_profile(MODBUS_TABLE).work_origin
    finally:
        sim.send_signal(signal.SIGINT)
        sim.wait(timeout=10)


def _cut_grbl(out: Path) -> list[str]:
    """Stream the job to the GRBL simulator, as on a real table."""
    with grbl_simulator(out) as (tty, log, origin):
        cellctl("stream", str(out / "pattern.nc"), "--port", str(tty), "--machine", TABLE, "--quiet",
                "--journal", str(out / "journal"), "--report", str(out / "stream.json"))
    compare(log, out / "pattern.nc", origin, start=origin)  # the operator jogged to the work zero
    return []


def compare(log: Path, program: Path, origin: Vec3, start: Vec3) -> None:
    """The simulator's executed-block log against the program's motion blocks (ground truth)."""
    executed = [json.loads(x) for x in log.read_text().splitlines() if x.strip()]
    moves = [tuple(r["end"]) for r in executed if r["mode"] in ("G0", "G1", "G2", "G3")]
    expected = _expected_ends(program, origin, start)
    got = moves[-len(expected):]
    # within 0.002 mm: a Modbus map carries positions as integer micrometres
    same = len(got) == len(expected) and all(abs(a - b) <= 0.002 for g, e in zip(got, expected)
                                             for a, b in zip(g, e))
    print(f"  {log.name}: {len(executed)} blocks executed; the job's {len(expected)} motion blocks "
          f"{'match the program exactly' if same else 'DIFFER from the program'}")
    if not same:
        raise SystemExit(1)


def _cut_modbus(out: Path) -> list[str]:
    """Stream the same job to the Modbus cutter simulator."""
    with modbus_simulator(out) as (url, log, origin):
        cellctl("stream", str(out / "pattern.nc"), "--modbus", url, "--machine", MODBUS_TABLE, "--quiet",
                "--journal", str(out / "modbus-journal"), "--report", str(out / "modbus-stream.json"))
    compare(log, out / "pattern.nc", origin, start=(0.0, 0.0, 0.0))
    return []


STEPS = [
    Step("capture: synthetic camera frames", ("sim_camera",), _capture,
         lambda o: [o / "frames", o / "frames" / "truth.json"]),
    Step("calibrate the camera", ("calibrate",), _calibrate, lambda o: [o / "camera.json"]),
    Step("reconstruct", ("reconstruct",), _reconstruct, lambda o: [o / "model" / "points.ply", o / "model" / "report.json"]),
    Step("flatten to a pattern", ("flatten",), _flatten, lambda o: [o / "pattern.dxf", o / "flatten.json"]),
    Step("CAM: pattern to G-code", ("cam",), _cam, lambda o: [o / "pattern.nc", o / "pattern.svg", o / "cam.json"]),
    Step("cut: stream to the GRBL simulator", ("sim_grbl", "machine", "stream"), _cut_grbl,
         lambda o: [o / "stream.json", o / "grbl-executed.jsonl"]),
    Step("cut: stream to the Modbus cutter simulator", ("sim_modbus", "stream"), _cut_modbus,
         lambda o: [o / "modbus-stream.json", o / "modbus-executed.jsonl"]),
]
