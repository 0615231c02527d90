"""LinuxCNC's ``rs274`` stand-alone interpreter as an independent G-code oracle.

``rs274`` (Debian package linuxcnc-uspace; ``make oracle`` unpacks it into ``.deps/linuxcnc``)
prints the canonical machine calls a program makes (``STRAIGHT_TRAVERSE``, ``STRAIGHT_FEED``,
``ARC_FEED``, ``SET_G5X_OFFSET`` ...). Its coordinates are in the program's units and relative to
the offsets in force; this module turns them into machine millimetres with its own bookkeeping
of the offset calls, so nothing here comes from ``cellctl.gcode``.

Feeds: rs274 itself turns G93 inverse time into units/min over each move's length (its
``SET_FEED_RATE`` before the move). Output precision: rs274 prints 4 decimals of the program unit (0.00005 mm in G21, 0.00127 mm
in G20), so a value it computed (an R-format arc's centre in inches) carries that rounding.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DEPS = Path(os.environ.get("CELLCTL_RS274_ROOT", ROOT / ".deps" / "linuxcnc"))
RS274 = DEPS / "usr" / "bin" / "rs274"
MM_PER_INCH = 25.4
#: tools T1..T99 so that T words are accepted; rs274 reads tool tables in inches (lengths 0 here)
TOOL_TABLE = "".join(f"T{n} P{n} Z0.0 D0.0 ;oracle tool\n" for n in range(1, 100))


def _problem() -> str | None:
    if not RS274.is_file():
        return f"LinuxCNC rs274 not found at {RS274} (run `make oracle` as root)"
    r = subprocess.run(["ldd", str(RS274)], capture_output=True, text=True,
                       env=dict(os.environ, LD_LIBRARY_PATH=str(DEPS / "usr" / "lib")))
    missing = [ln.split()[0] for ln in r.stdout.splitlines() if "not found" in ln]
    if missing:
        return f"LinuxCNC rs274 lacks {', '.join(sorted(set(missing)))} (run `make oracle` as root)"
    return None


def require_rs274() -> None:
    """Skip with the reason outside CI; under CI (``CI`` set) a missing oracle is a failure."""
    why = _problem()
    if why is None:
        return
    if os.environ.get("CI", "").lower() not in ("", "0", "false", "no"):
        pytest.fail(f"CI: {why}", pytrace=False)
    pytest.skip(why)


@dataclass(frozen=True)
class Move:
    """One canonical motion in machine mm: ``kind`` rapid | line | arc; ``feed`` mm/min (0 rapid).

    Arcs: ``center`` the machine point on the plane through the start, ``turn`` +1 CCW / -1 CW
    (LinuxCNC's sign convention: G3 positive, G2 negative), ``plane`` G17 | G18 | G19.
    """

    kind: str
    start: tuple[float, float, float]
    end: tuple[float, float, float]
    feed: float
    center: tuple[float, float, float] | None = None
    turn: int = 0
    plane: str = "G17"


_CALL = re.compile(r"^\s*\d+\s+N\S*\s+([A-Z_0-9]+)\((.*)\)\s*$")
_PLANES = {"CANON_PLANE_XY": "G17", "CANON_PLANE_XZ": "G18", "CANON_PLANE_YZ": "G19"}
#: ARC_FEED(first_end, second_end, first_axis, second_axis, rotation, axis_end, ...): the machine
#: axes of "first", "second" and the linear axis per plane (LinuxCNC canon: XZ plane is Z, X)
_ARC_AXES = {"G17": (0, 1, 2), "G18": (2, 0, 1), "G19": (1, 2, 0)}


class Rs274Error(AssertionError):
    """rs274 rejected the program: its message and the offending line."""


def run_rs274(program: list[str] | str, workdir: Path | None = None) -> list[str]:
    """The canonical call lines rs274 prints for ``program`` (raises :class:`Rs274Error` on an error)."""
    text = program if isinstance(program, str) else "\n".join(program)
    tmp = Path(tempfile.mkdtemp(prefix="rs274-", dir=workdir))
    try:
        (tmp / "prog.ngc").write_text(text + "\nM2\n")
        (tmp / "tool.tbl").write_text(TOOL_TABLE)
        (tmp / "vars.var").write_text("")          # parameters start at 0 (G28/G30 home: machine 0)
        # HOME: this rs274 keeps its tool table in $HOME/.tool.mmap; one per run so runs never share it
        env = dict(os.environ, HOME=str(tmp), LD_LIBRARY_PATH=str(DEPS / "usr" / "lib"))
        r = subprocess.run([str(RS274), "-g", "-t", "tool.tbl", "-v", "vars.var", "prog.ngc"], cwd=tmp,
                           env=env, capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    calls = [ln for ln in r.stdout.splitlines() if _CALL.match(ln)]
    errors = [ln for ln in r.stdout.splitlines() + r.stderr.splitlines()
              if ln.strip() and not _CALL.match(ln) and ln.strip() != "executing"]
    if r.returncode != 0 or errors:
        raise Rs274Error(f"rs274 exit {r.returncode}: {' | '.join(errors[-3:])}")
    return calls


def _nums(args: str) -> list[float]:
    return [float(v) for v in re.split(r"[ ,]+", args.strip()) if v]


def canonical_moves(calls: list[str]) -> list[Move]:
    """Machine-mm moves from rs274's canonical calls (zero-length straight moves dropped)."""
    unit = 1.0
    g5x = [0.0, 0.0, 0.0]
    g92 = [0.0, 0.0, 0.0]
    tlo = [0.0, 0.0, 0.0]
    feed = 0.0           # units/min: rs274 converts G93 inverse time over each move's length itself
    plane = "G17"
    pos = (0.0, 0.0, 0.0)
    moves: list[Move] = []

    def machine(v: list[float]) -> tuple[float, float, float]:
        return (v[0] * unit + g5x[0] + g92[0] + tlo[0], v[1] * unit + g5x[1] + g92[1] + tlo[1],
                v[2] * unit + g5x[2] + g92[2] + tlo[2])

    for ln in calls:
        m = _CALL.match(ln)
        assert m is not None
        name, args = m.group(1), m.group(2)
        if name == "USE_LENGTH_UNITS":
            unit = MM_PER_INCH if "INCHES" in args else 1.0
        elif name == "SET_G5X_OFFSET":       # offsets arrive in the units in force when they are set
            g5x = [v * unit for v in _nums(args)[1:4]]
        elif name == "SET_G92_OFFSET":
            g92 = [v * unit for v in _nums(args)[0:3]]
        elif name == "USE_TOOL_LENGTH_OFFSET":
            tlo = [v * unit for v in _nums(args)[0:3]]
        elif name == "SET_FEED_RATE":
            feed = _nums(args)[0]
        elif name == "SELECT_PLANE":
            plane = _PLANES[args.strip()]
        elif name in ("STRAIGHT_TRAVERSE", "STRAIGHT_FEED"):
            end = machine(_nums(args)[0:3])
            length = math.dist(pos, end)
            if length > 1e-7:
                rapid = name == "STRAIGHT_TRAVERSE"
                f = 0.0 if rapid else feed * unit
                moves.append(Move("rapid" if rapid else "line", pos, end, f))
            pos = end
        elif name == "ARC_FEED":
            v = _nums(args)
            i0, i1, il = _ARC_AXES[plane]
            e = [0.0, 0.0, 0.0]
            c = [0.0, 0.0, 0.0]
            e[i0], e[i1], e[il] = v[0], v[1], v[5]
            c[i0], c[i1] = v[2], v[3]
            end = machine(e)
            center_m = list(machine(c))
            center_m[il] = pos[il]      # the centre on the plane through the start
            turn = int(v[4])
            moves.append(Move("arc", pos, end, feed * unit, tuple(center_m), turn, plane))
            pos = end
    return moves


def oracle_moves(program: list[str] | str) -> list[Move]:
    """Run ``program`` through rs274 and return its moves in machine mm."""
    return canonical_moves(run_rs274(program))
