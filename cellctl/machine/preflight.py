"""Pre-flight checks run before the first byte is sent.

One lazy pass over the program through :class:`cellctl.gcode.Interpreter` (Grbl semantics,
machine coordinates in mm): every block end (and arc chord point) is checked against the travel
envelope; the line rate each feed move demands (feed / segment length, lines/s) is compared with
what the firmware can plan (~400 lines/s); the run time is estimated with the streaming
:class:`cellctl.motion.Estimator` (acceleration and look-ahead included; planner state carries over,
so the total equals :func:`cellctl.motion.estimate_time` over the whole program), which also gives
time marks for the progress ETA every ``chunk`` blocks. Constant memory whatever the program length.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from cellctl.errors import GcodeError
from cellctl.gcode import Interpreter, arc_points
from cellctl.profile import Envelope, Kinematics
from drivers.grbl.program import ProgramLine

if TYPE_CHECKING:
    from cellctl.motion import Estimator

Vec3 = tuple[float, float, float]

#: lines/s Grbl 1.1 on an AVR can parse and plan (grbl-protocol.md "Throughput physics")
FIRMWARE_LINE_RATE = 400.0
MAX_LISTED = 50


@dataclass(frozen=True)
class LineIssue:
    line: int
    text: str


@dataclass
class PreflightReport:
    """What pre-flight found. ``envelope``/``gcode_errors`` list at most ``MAX_LISTED`` lines; counts are exact."""

    lines_total: int = 0
    envelope: list[LineIssue] = field(default_factory=list)
    envelope_count: int = 0
    gcode_errors: list[LineIssue] = field(default_factory=list)
    gcode_error_count: int = 0
    rate_count: int = 0                 # feed moves needing more than max_line_rate lines/s
    rate_lines: list[int] = field(default_factory=list)
    worst_rate: float = 0.0             # lines/s
    worst_rate_line: int = 0
    estimate_s: float | None = None     # run time, s
    time_marks: list[tuple[int, float]] = field(default_factory=list)   # (source line, s from start)
    end_position: Vec3 | None = None

    @property
    def ok(self) -> bool:
        return self.envelope_count == 0

    def warnings(self, max_line_rate: float = FIRMWARE_LINE_RATE) -> list[str]:
        out = []
        if self.rate_count:
            out.append(f"{self.rate_count} feed move(s) need more than {max_line_rate:.0f} lines/s "
                       f"(worst {self.worst_rate:.0f} lines/s at line {self.worst_rate_line}); motion will stutter "
                       f"— lines {_ranges(self.rate_lines)}{' ...' if self.rate_count > len(self.rate_lines) else ''}")
        if self.gcode_error_count:
            first = self.gcode_errors[0]
            out.append(f"{self.gcode_error_count} line(s) the controller will reject; first: line {first.line}: "
                       f"{first.text}")
        return out

    def envelope_message(self, where: str) -> str:
        lines = _ranges([i.line for i in self.envelope])
        more = " ..." if self.envelope_count > len(self.envelope) else ""
        first = self.envelope[0]
        return (f"{where}: {self.envelope_count} move(s) leave the machine travel: lines {lines}{more} "
                f"(line {first.line}: {first.text})")


def _ranges(nums: list[int]) -> str:
    """``[1,2,3,7]`` -> ``"1-3, 7"``."""
    out: list[str] = []
    start = prev = None
    for n in nums:
        if start is None:
            start = prev = n
        elif n == prev + 1:  # type: ignore[operator]
            prev = n
        else:
            out.append(f"{start}" if start == prev else f"{start}-{prev}")
            start = prev = n
    if start is not None:
        out.append(f"{start}" if start == prev else f"{start}-{prev}")
    return ", ".join(out)


def _check_point(p: Vec3, env: Envelope, line: int, rep: PreflightReport, seen: set[int]) -> None:
    bad = env.violations(p)
    if bad and line not in seen:
        seen.add(line)
        rep.envelope_count += 1
        if len(rep.envelope) < MAX_LISTED:
            rep.envelope.append(LineIssue(line, ", ".join(bad)))


def _mark(rep: PreflightReport, est: Estimator, recent: deque[tuple[int, int]], capacity: int) -> None:
    """Time mark at the newest line all of whose moves are done: at most ``capacity`` moves stay buffered."""
    done = est.moves - capacity
    line = next((ln for queued, ln in reversed(recent) if queued <= done), None)
    if line is not None and (not rep.time_marks or rep.time_marks[-1][0] < line):
        rep.time_marks.append((line, est.elapsed))


def preflight(lines: Iterable[ProgramLine], envelope: Envelope, kin: Kinematics,
              wcs: dict[str, Vec3] | None = None, g92: Vec3 | None = None, start: Vec3 = (0.0, 0.0, 0.0),
              max_line_rate: float = FIRMWARE_LINE_RATE, estimate: bool = True, chunk: int = 500,
              interpreter: Interpreter | None = None) -> PreflightReport:
    """Check a program (lazy iterable of lines) against the machine; see the module docstring.

    ``wcs``/``g92``: the controller's work offsets (``$#``, machine mm); ``start``: its machine
    position (mm). ``interpreter`` may be given to continue from a known parser state (resume).
    A time mark ``(line, s)`` is added every ``chunk`` blocks: ``line`` is the last line whose moves
    have all left the estimator's planner buffer, ``s`` the time they take from the start.
    """
    from cellctl.motion import Estimator   # the shared kinematic model

    interp = interpreter or Interpreter(position=start, wcs=wcs)
    if g92 is not None and interpreter is None:
        interp.g92 = g92
    rep = PreflightReport()
    seen: set[int] = set()
    est = Estimator(kin)
    recent: deque[tuple[int, int]] = deque(maxlen=kin.planner_blocks + 1)   # (moves queued after line, line)
    since_mark = 0
    last_line = 0
    for pl in lines:
        rep.lines_total += 1
        last_line = pl.source
        if pl.text.startswith("$") and not pl.text.startswith("$J="):
            continue      # a system command ($x=, $H, ...): the controller's, not G-code
        try:
            blocks = interp.execute(pl.text, pl.source)
        except GcodeError as err:
            rep.gcode_error_count += 1
            if len(rep.gcode_errors) < MAX_LISTED:
                rep.gcode_errors.append(LineIssue(pl.source, str(err)))
            continue
        for b in blocks:
            if b.kind == "arc":
                for p in arc_points(b, kin.arc_tolerance):
                    _check_point(p, envelope, pl.source, rep, seen)
            if b.kind in ("rapid", "line", "arc", "jog"):
                _check_point(b.end, envelope, pl.source, rep, seen)
            if b.kind == "line" and b.feed > 0:
                length = sum((e - s) ** 2 for s, e in zip(b.start, b.end)) ** 0.5
                if length > 1e-9:
                    rate = b.feed / 60.0 / length
                    if rate > max_line_rate:
                        rep.rate_count += 1
                        if len(rep.rate_lines) < MAX_LISTED:
                            rep.rate_lines.append(pl.source)
                    if rate > rep.worst_rate:
                        rep.worst_rate, rep.worst_rate_line = rate, pl.source
        if estimate and blocks:
            queued = est.moves
            est.add(blocks)
            if est.moves > queued:
                recent.append((est.moves, pl.source))
            since_mark += len(blocks)
            if since_mark >= chunk:
                since_mark = 0
                _mark(rep, est, recent, kin.planner_blocks)
    if estimate:
        elapsed = est.finish()
        rep.estimate_s = elapsed
        if last_line and (not rep.time_marks or rep.time_marks[-1][0] < last_line):
            rep.time_marks.append((last_line, elapsed))
    rep.end_position = interp.position
    return rep


__all__ = ["preflight", "PreflightReport", "LineIssue", "FIRMWARE_LINE_RATE"]
