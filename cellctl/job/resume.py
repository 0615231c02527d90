"""Where to resume a journalled job, and the lines that bring the machine back there safely.

What is known after each kind of crash (docs/grbl.md "Resume policy"):

- **The sender died** (killed, crashed, host lost power): the controller went on and executed
  every complete line it had received. The journal's last ``S`` record (written before the
  bytes) bounds what was sent; only the very last line may have been cut mid-bytes. Once the
  controller is Idle, its position tells which: at the end of line S, S ran; at the end of S-1
  (and S moves elsewhere), S was cut and is sent again. A partial line still in the RX buffer
  is cleared by a soft reset while Idle (no alarm, position kept) before anything is sent.
- **The controller was reset or lost power mid-job**: acknowledged lines still in its planner
  were dropped; the tool stopped somewhere inside one line. After the operator unlocks (``$X``)
  or homes, the machine position is searched on the program path, forward from a lower bound
  (the line acknowledged at the last journalled status report, less ``lookback`` lines that may
  have sat in the planner); the line whose path passes closest to the position (within ``tol``;
  near-ties to the earliest) is re-run from its start, reached by the re-entry moves: up to safe
  Z, across, down at the plunge feed.
- Nothing matches: no automatic resume (the operator may name the line with ``resume_from``).

Pure: program lines, the journal summary and the controller's position in; a :class:`ResumePlan` out.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

from cellctl.errors import JournalError
from cellctl.gcode import Block, Interpreter, ModalState, arc_points
from cellctl.gcode.state import MM_PER_INCH, fmt_num
from cellctl.job.journal import JournalSummary
from drivers.grbl.program import ProgramLine

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class ResumePlan:
    """Resume at source line ``start_line`` after sending ``prelude`` (restore + re-entry lines)."""

    start_line: int
    prelude: tuple[str, ...]
    reentry: bool            # re-entry moves included (the tool was not at the resume point)
    reason: str
    state: ModalState
    interpreter: Interpreter  # parser state just before ``start_line`` (for pre-flight of the rest)


@dataclass
class _Seg:
    line: int
    start: Vec3
    end: Vec3
    path: list[Vec3]
    motion: bool


def _dist_point_segment(p: Vec3, a: Vec3, b: Vec3) -> float:
    ab = [b[i] - a[i] for i in range(3)]
    ap = [p[i] - a[i] for i in range(3)]
    L2 = sum(c * c for c in ab)
    t = 0.0 if L2 == 0 else max(0.0, min(1.0, sum(ab[i] * ap[i] for i in range(3)) / L2))
    q = [a[i] + t * ab[i] for i in range(3)]
    return sum((p[i] - q[i]) ** 2 for i in range(3)) ** 0.5


def _dist(a: Vec3, b: Vec3) -> float:
    return sum((a[i] - b[i]) ** 2 for i in range(3)) ** 0.5


#: positions in status reports carry 3 decimals: distances closer than this are a tie, mm
ROUNDING_MM = 0.002
#: the tool is at a point only closer than this (mm): below any status report's rounding, so any
#: deviation a report shows gets a move to the exact point (a sub-step move is a no-op on the controller)
AT_POINT_MM = 1e-4


def _path_dist(p: Vec3, path: list[Vec3]) -> float:
    """Distance (mm) from ``p`` to the polyline ``path``."""
    return min(_dist_point_segment(p, path[i], path[i + 1]) for i in range(len(path) - 1))


def _segment(line: int, start: Vec3, blocks: list[Block], arc_tol: float) -> _Seg:
    path = [start]
    for b in blocks:
        if b.kind == "arc":
            path.extend(arc_points(b, arc_tol))
        elif b.is_motion:
            path.append(b.end)
    end = path[-1]
    return _Seg(line, start, end, path, len(path) > 1 and _dist(start, end) > 0 or len(path) > 2)


def plan_resume(program: Iterable[ProgramLine], summary: JournalSummary, mpos: Vec3, *,
                wcs: dict[str, Vec3], g92: Vec3 = (0.0, 0.0, 0.0), start_position: Vec3 = (0.0, 0.0, 0.0),
                safe_z: float, z_max: float = 0.0, plunge_feed: float, arc_tolerance: float = 0.002,
                tol: float = 0.02, lookback: int = 200, resume_from: int | None = None) -> ResumePlan:
    """Decide the resume line and build the prelude. ``mpos``: the controller's machine position now (mm).

    ``safe_z`` is the profile's safe height in work coordinates (mm); ``z_max`` the top of the
    machine's Z travel (machine mm); ``plunge_feed`` mm/min; ``tol`` the position match, mm.
    """
    if summary.ended == "finished":
        raise JournalError("the journalled job already finished; nothing to resume")
    sent, acked = summary.last_sent, summary.last_acked
    lo = max(1, (summary.last_position[0] if summary.last_position else acked) - lookback)
    interp = Interpreter(position=start_position, wcs=wcs)
    interp.g92 = g92
    window: deque[tuple[_Seg, Interpreter]] = deque()
    target_hi = max(sent, resume_from or 0)
    rejected = {line for line, _code in summary.errors}
    for pl in program:
        if pl.source > target_hi:
            break
        before = interp.copy() if pl.source >= lo or pl.source == resume_from else None
        start = interp.position
        blocks: list[Block] = []
        system = pl.text.startswith("$") and not pl.text.startswith("$J=")
        if pl.source not in rejected and not system:   # error:N answered: it did nothing; '$x=': no G-code
            try:
                blocks = interp.execute(pl.text, pl.source)
            except Exception:
                blocks = []
        if before is not None:
            window.append((_segment(pl.source, start, blocks, arc_tolerance), before))
    if resume_from is not None:
        for seg, before in window:
            if seg.line == resume_from:
                return _build(seg, before, mpos, safe_z, z_max, plunge_feed, tol,
                              f"operator chose line {resume_from}")
        raise JournalError(f"--resume-from {resume_from}: no such program line")
    if not window:
        raise JournalError("journal records no sent lines; start the job afresh")
    segs = list(window)
    last_seg, last_before = segs[-1]
    # sender died: controller idle at the end of S (S ran) or of S-1 (S was cut)
    if last_seg.line == sent:
        if _dist(mpos, last_seg.end) <= tol and last_seg.motion:
            return _after(last_seg, interp, sent, mpos, safe_z, z_max, plunge_feed, tol,
                          f"line {sent} ran (machine at its end)")
        if _dist(mpos, last_seg.start) <= tol:
            return _build(last_seg, last_before, mpos, safe_z, z_max, plunge_feed, tol,
                          f"line {sent} was not executed (machine at its start)")
    # controller reset: the line from the lower bound whose path passes closest to the position
    # (within tol). A line is done only when the machine is at its end to the status report's
    # rounding (ROUNDING_MM), never merely within tol: a tool stopped 0.01 mm short of a corner
    # has not cut that 0.01 mm, so the line is re-run. Near-ties (within ROUNDING_MM) go to the
    # earliest line: re-cut rather than skip.
    best: tuple[float, _Seg, Interpreter] | None = None
    for seg, before in segs:
        if not seg.motion or _dist(mpos, seg.end) <= ROUNDING_MM:
            continue      # no motion, or finished: the next motion line starts here
        d = _path_dist(mpos, seg.path)
        if d <= tol and (best is None or d < best[0] - ROUNDING_MM):
            best = (d, seg, before)
    if best is not None:
        _d, seg, before = best
        return _build(seg, before, mpos, safe_z, z_max, plunge_feed, tol,
                      f"machine stopped inside line {seg.line}; re-running it from its start")
    raise JournalError(f"machine position {tuple(round(v, 3) for v in mpos)} is not on the program path "
                       f"between lines {lo} and {sent}; home the machine and resume with --resume-from LINE")


def _after(seg: _Seg, interp_after: Interpreter, sent: int, mpos: Vec3, safe_z: float, z_max: float,
           plunge: float, tol: float, reason: str) -> ResumePlan:
    fake = _Seg(sent + 1, seg.end, seg.end, [seg.end], False)
    return _build(fake, interp_after, mpos, safe_z, z_max, plunge, tol, reason)


def _build(seg: _Seg, before: Interpreter, mpos: Vec3, safe_z: float, z_max: float, plunge: float,
           tol: float, reason: str) -> ResumePlan:
    state = before.state
    restore = state.restore_lines()
    prelude: list[str] = []
    target = seg.start
    away = _dist(mpos, target)
    reentry = away > AT_POINT_MM     # not exactly at the start: moves needed
    scale = MM_PER_INCH if state.units == "G20" else 1.0
    if away > tol:
        # after the soft reset the parser is G21 G90: machine-coordinate moves in mm
        wco_z = before.wco()[2]
        safe_mz = min(z_max, safe_z + wco_z)
        up = max(safe_mz, mpos[2]) if mpos[2] > safe_mz else safe_mz
        if mpos[2] < up - tol:
            prelude.append(f"G53G0Z{fmt_num(up)}")
        prelude.append(f"G53G0X{fmt_num(target[0])}Y{fmt_num(target[1])}")
        prelude.extend(restore)
        if state.feed_mode == "G93":
            prelude.append("G94")   # the plunge's F is mm/min (inch/min); the restore after it sets G93 again
        if target[2] < up - tol:
            prelude.append(f"G53G1Z{fmt_num(target[2] / scale)}F{fmt_num(plunge / scale)}")
        elif abs(target[2] - up) > tol:
            prelude.append(f"G53G0Z{fmt_num(target[2] / scale)}")
    elif reentry:
        # within tol of the start, on the cut: back to the exact start at the plunge feed, no retract
        # (a G91 line must start where it started the first time, or everything after it shifts)
        # (in mm and mm/min, so that the start is met to 0.0001 mm in an inch job too; the restore
        # after it sets the job's units and feed mode again)
        prelude.extend(restore)
        if state.units == "G20" or state.feed_mode == "G93":
            prelude.append("G21G94")
        prelude.append("G53G1" + "".join(f"{a}{fmt_num(v)}" for a, v in zip("XYZ", target)) + f"F{fmt_num(plunge)}")
    prelude.extend(restore)
    if any(abs(v) > 1e-9 for v in before.g92):
        c = before.wcs[state.wcs]
        vals = [(target[i] - c[i] - before.g92[i] - (before.tlo if i == 2 else 0.0)) / scale for i in range(3)]
        prelude.append("G92" + "".join(f"{a}{fmt_num(v)}" for a, v in zip("XYZ", vals)))
    return ResumePlan(seg.line, tuple(prelude), reentry, reason, state, before)


__all__ = ["ResumePlan", "plan_resume"]
