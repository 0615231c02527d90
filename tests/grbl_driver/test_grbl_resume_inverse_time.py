"""Resume planner in G93 (inverse time): the re-entry plunge runs at the plunge feed in mm/min and
the prelude leaves the parser in G93 with the program's feed (pure: no port)."""

from __future__ import annotations

import pytest

from cellctl.gcode import Interpreter
from cellctl.job.journal import JobJournal, read_journal
from cellctl.job.resume import plan_resume
from drivers.grbl.program import clean_program

PLUNGE = 200.0   # mm/min


def _plan(tmp_path, prog: list[str], sent: int, mpos_on_line: int, fraction: float):
    """Journal ``sent`` lines, stop the machine ``fraction`` of the way along line ``mpos_on_line``."""
    pls = list(clean_program(prog))
    ref = Interpreter()
    before = None
    for pl in pls:
        if pl.source == mpos_on_line:
            before = ref.copy()
        blocks = ref.execute(pl.text, pl.source)
        if pl.source == mpos_on_line:
            a, b = blocks[-1].start, blocks[-1].end
            mpos = tuple(a[i] + fraction * (b[i] - a[i]) for i in range(3))
    assert before is not None
    j = JobJournal(tmp_path, header={"sha256": "x"}, interpreter=Interpreter())
    for pl in pls[:sent]:
        j.on_sent(pl)
        j.on_ack(pl, True, None)
    j.close()
    p = plan_resume(pls, read_journal(tmp_path), mpos, wcs={"G54": (0.0, 0.0, 0.0)}, safe_z=5.0, z_max=0.0,
                    plunge_feed=PLUNGE)
    return p, before, mpos


def _replay(plan, before: Interpreter, mpos):
    it = Interpreter(position=mpos, wcs={"G54": before.wcs["G54"]})
    blocks = []
    for text in plan.prelude:
        blocks += it.execute(text.replace(" ", ""), 0)
    return it, blocks


@pytest.mark.parametrize("units,scale", [("G21", 1.0), ("G20", 25.4)])
def test_reentry_plunge_runs_in_mm_per_minute_then_g93_is_restored(tmp_path, units: str, scale: float) -> None:
    d = 1.0 / scale   # program units per mm
    prog = [f"{units}G90G94", "G10L2P1X-100Y-100Z-10", f"G0Z{5 * d:g}", "G0X0Y0", "M3S1000",
            f"G1Z{-1 * d:g}F{200 * d:g}", "G93", f"G1X{10 * d:g}F2", f"G1Y{10 * d:g}F4", f"G1X0F3",
            f"G1Y0F2", "G94", "G0Z5"]
    p, before, mpos = _plan(tmp_path, prog, sent=10, mpos_on_line=9, fraction=0.5)
    assert p.start_line == 9 and p.reentry
    assert before.state.feed_mode == "G93"
    after, blocks = _replay(p, before, mpos)
    plunges = [b for b in blocks if b.kind == "line"]
    assert len(plunges) == 1 and plunges[0].end[2] < plunges[0].start[2]          # straight down
    assert plunges[0].feed == pytest.approx(PLUNGE, abs=0.002)   # mm/min, not inverse time (F has 4 decimals in G20)
    assert after.state.feed_mode == "G93" and after.state == before.state           # F4, G93, M3 S1000 ...
    assert after.position == pytest.approx(before.position, abs=0.002)   # G20: words carry 0.0001 inch
    # the resumed line then runs in inverse time as the first time: F4 over 10 mm = 40 mm/min
    (blk,) = after.execute(prog[8], 9)
    assert blk.feed == pytest.approx(4 * 10.0, rel=1e-6)


def test_g94_job_prelude_has_no_extra_feed_mode_line(tmp_path) -> None:
    prog = ["G21G90G94", "G0Z5", "G0X0Y0", "G1Z-1F200", "G1X10F600", "G1Y10", "G1X0", "G0Z5"]
    p, before, mpos = _plan(tmp_path, prog, sent=7, mpos_on_line=6, fraction=0.5)
    after, blocks = _replay(p, before, mpos)
    assert "G94" not in p.prelude
    assert [b.feed for b in blocks if b.kind == "line"] == [pytest.approx(PLUNGE)]
    assert after.state == before.state and after.state.feed == 600.0
