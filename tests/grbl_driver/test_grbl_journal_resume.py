"""Journal round trip and the resume planner (pure: no port)."""

from __future__ import annotations

import pytest

from cellctl.errors import JournalError
from cellctl.gcode import Interpreter
from cellctl.job.journal import JobJournal, read_journal
from cellctl.job.resume import plan_resume
from drivers.grbl.program import ProgramLine, clean_program

PROG = ["G21G90G94", "G10L2P1X-100Y-100Z-10", "G0Z5", "G0X0Y0", "M3S1000", "G1Z-1F200", "F600",
        "G1X10Y0", "G1X10Y10", "G1X0Y10", "G1X0Y0", "G0Z5", "M5"]


def lines() -> list[ProgramLine]:
    return list(clean_program(PROG))


def ends() -> dict[int, tuple[float, float, float]]:
    it = Interpreter()
    out = {}
    for n, t in enumerate(PROG, 1):
        it.execute(t, n)
        out[n] = it.position
    return out


def journal(tmp_path, sent: int, acked: int, pos_line: int | None = None, ended: str | None = None):
    j = JobJournal(tmp_path, header={"sha256": "x", "lines_total": len(PROG), "wcs": {}, "g92": [0, 0, 0]},
                   interpreter=Interpreter())
    for pl in lines():
        if pl.source <= sent:
            j.on_sent(pl)
        if pl.source <= acked:
            j.on_ack(pl, True, None)
    if pos_line is not None:
        j.on_position(pos_line, ends()[pos_line], "Run")
    if ended:
        j.on_end(ended, "done")
    j.close()
    return read_journal(tmp_path)


def plan(summary, mpos, **kw):
    return plan_resume(lines(), summary, mpos, wcs={}, safe_z=5.0, z_max=0.0, plunge_feed=200.0, **kw)


def test_journal_round_trip_keeps_latest_values_and_modal_state(tmp_path) -> None:
    s = journal(tmp_path, sent=10, acked=9, pos_line=8)
    assert (s.last_sent, s.last_acked, s.acked_count) == (10, 9, 9)
    assert s.modal is not None and s.modal.spindle == "M3" and s.modal.feed == 600.0 and s.modal.motion == "G1"
    assert s.last_position is not None and s.last_position[0] == 8 and s.ended is None


def test_torn_last_record_is_ignored_and_corruption_is_named(tmp_path) -> None:
    journal(tmp_path, sent=5, acked=5)
    p = tmp_path / "journal.log"
    p.write_text(p.read_text() + "A 6")            # no newline: a crash mid-write
    assert read_journal(tmp_path).last_acked == 5
    p.write_text(p.read_text() + "\nQ what\n")
    with pytest.raises(JournalError, match="journal.log:"):
        read_journal(tmp_path)
    with pytest.raises(JournalError):
        read_journal(tmp_path / "nowhere")


def test_sender_died_machine_at_end_of_last_sent_line(tmp_path) -> None:
    s = journal(tmp_path, sent=9, acked=8, pos_line=8)
    p = plan(s, ends()[9])
    assert p.start_line == 10 and not p.reentry
    assert p.prelude[0].startswith("G21") and any("M3" in x for x in p.prelude)   # spindle restored


def test_sender_died_last_line_cut_machine_at_its_start(tmp_path) -> None:
    s = journal(tmp_path, sent=9, acked=8, pos_line=8)
    p = plan(s, ends()[8])
    assert p.start_line == 9 and not p.reentry


def test_controller_reset_inside_a_line_re_runs_it_with_reentry(tmp_path) -> None:
    s = journal(tmp_path, sent=11, acked=11, pos_line=8)
    e = ends()
    mid = ((e[8][0] + e[9][0]) / 2, (e[8][1] + e[9][1]) / 2, e[9][2])     # stopped halfway along line 9
    p = plan(s, mid)
    assert p.start_line == 9 and p.reentry
    pre = list(p.prelude)
    assert pre[0] == "G53G0Z-5"                      # up to safe Z (work 5 = machine -5) first
    assert pre[1] == f"G53G0X{e[8][0]:g}Y{e[8][1]:g}"   # across to the start of line 9
    down = [x for x in pre if x.startswith("G53G1Z")]
    assert down == ["G53G1Z-11F200"]                 # down at the plunge feed
    assert pre.index(down[0]) > pre.index(next(x for x in pre if "M3" in x))   # spindle on before plunging
    assert pre[-1].startswith(("S", "M", "G", "F"))


def test_reset_just_short_of_a_corner_re_runs_the_line_not_the_next(tmp_path) -> None:
    # decelerating into the corner at the end of line 9 (10, 10), the reset stops the tool 0.01 mm
    # short: line 9 is not done (a 0.01 mm stub would be left uncut), so it is re-run, never skipped
    s = journal(tmp_path, sent=11, acked=11, pos_line=8)
    e = ends()
    short = (e[9][0], e[9][1] - 0.01, e[9][2])
    p = plan(s, short)
    assert p.start_line == 9 and p.reentry
    pre = list(p.prelude)
    assert pre[0] == "G53G0Z-5" and pre[1] == f"G53G0X{e[8][0]:g}Y{e[8][1]:g}"   # up, across to its start
    assert [x for x in pre if x.startswith("G53G1Z")] == ["G53G1Z-11F200"]      # down at the plunge feed
    at_end = plan(s, (e[9][0], e[9][1] - 0.0004, e[9][2]))   # at the end to the status report's rounding
    assert at_end.start_line == 10


def test_reset_just_past_a_line_start_returns_to_the_exact_start_without_retract(tmp_path) -> None:
    # 0.01 mm into line 10 (from (10, 10) towards (0, 10)): the line re-runs from its exact start,
    # reached by a feed move on the cut (no retract); even 0.0015 mm in (inside the status rounding) the
    # move is made, so the re-run starts exactly where the line did; exactly at the start, no move at all
    s = journal(tmp_path, sent=11, acked=11, pos_line=8)
    e = ends()
    p = plan(s, (e[9][0] - 0.01, e[9][1], e[9][2]))
    assert p.start_line == 10 and p.reentry
    moves = [x for x in p.prelude if x.startswith("G53")]
    assert moves == [f"G53G1X{e[9][0]:g}Y{e[9][1]:g}Z{e[9][2]:g}F200"]
    assert p.prelude.index(moves[0]) > p.prelude.index(next(x for x in p.prelude if "M3" in x))
    near = plan(s, (e[9][0] - 0.0015, e[9][1], e[9][2]))
    assert near.start_line == 10 and near.reentry
    assert [x for x in near.prelude if x.startswith("G53")] == moves
    exact = plan(s, e[9])
    assert exact.start_line == 10 and not exact.reentry
    assert not [x for x in exact.prelude if x.startswith("G53")]


def test_just_past_the_start_of_an_inch_line_the_feed_back_meets_the_start_exactly(tmp_path) -> None:
    prog = ["G20G90G94", "G10L2P1X-100Y-100Z-10", "G0Z0.2", "G0X0Y0", "M3S1000", "G1Z-0.04F10", "G93",
            "G1X1.2345F2", "G1Y0.6789F3", "G1X0F2", "G94", "G0Z0.2"]
    pls = list(clean_program(prog))
    ref = Interpreter()
    before = {}
    for pl in pls:
        before[pl.source] = ref.copy()
        ref.execute(pl.text, pl.source)
    j = JobJournal(tmp_path, header={"sha256": "x"}, interpreter=Interpreter())
    for pl in pls[:10]:
        j.on_sent(pl)
        j.on_ack(pl, True, None)
    j.close()
    start9 = before[9].position                       # line 9 (G1 Y0.6789) starts at the end of line 8
    mpos = (start9[0], start9[1] + 0.013, start9[2])   # 0.013 mm into it
    wcs = {"G54": (0.0, 0.0, 0.0)}
    p = plan_resume(pls, read_journal(tmp_path), mpos, wcs=wcs, safe_z=5.0, z_max=0.0, plunge_feed=200.0)
    assert p.start_line == 9 and p.reentry and not any(x.startswith("G53G0") for x in p.prelude)
    after = _replay_prelude(p, {"G54": before[9].wcs["G54"]}, mpos)
    assert after.position == pytest.approx(start9, abs=1e-4)      # the start itself, not 0.0013 mm off
    assert after.state == before[9].state                          # G20, G93, F3 ... as before line 9


def test_position_off_the_path_is_refused_and_operator_may_choose(tmp_path) -> None:
    s = journal(tmp_path, sent=11, acked=11, pos_line=8)
    with pytest.raises(JournalError, match="not on the program path"):
        plan(s, (-50.0, -50.0, -11.0))
    p = plan(s, (-50.0, -50.0, -11.0), resume_from=10)
    assert p.start_line == 10 and p.reentry


def test_finished_job_has_nothing_to_resume(tmp_path) -> None:
    s = journal(tmp_path, sent=13, acked=13, ended="finished")
    with pytest.raises(JournalError, match="already finished"):
        plan(s, ends()[13])


def test_near_a_reversal_the_closest_line_wins_not_the_first_within_tolerance(tmp_path) -> None:
    """Zigzag lines meet at sharp vertices; 1 mm past one, the previous line is still within 0.02 mm."""
    prog = ["G21G90G94", "G1F1000"] + [f"G1X{150 if i % 2 else 0}Y{i * 0.5}" for i in range(1, 12)]
    pls = list(clean_program(prog))
    j = JobJournal(tmp_path, header={"sha256": "x"}, interpreter=Interpreter())
    for pl in pls:
        j.on_sent(pl)
        j.on_ack(pl, True, None)
    j.close()
    s = read_journal(tmp_path)
    # line 6 runs (150, 1.5) -> (0, 2.0), right after line 5 came up to (150, 1.5); 1 mm along line 6:
    x = 150 - 1.0
    y = 1.5 + 0.5 * (1.0 / 150)
    p = plan_resume(pls, s, (x, y, 0.0), wcs={}, safe_z=5.0, z_max=0.0, plunge_feed=200.0)
    assert p.start_line == 6          # the first line within 0.02 mm would have been line 5 (a full re-cut)


def _replay_prelude(plan, wcs, mpos):
    """Run the prelude on a freshly reset parser standing at ``mpos``: where does it leave the machine?"""
    it = Interpreter(position=mpos, wcs=wcs)
    for text in plan.prelude:
        it.execute(text.replace(" ", ""), 0)
    return it


def test_prelude_restores_modal_state_offsets_and_position_exactly(tmp_path) -> None:
    prog = ["G20G90G94", "G10L2P1X-100Y-100Z-10", "G92X1Y1", "G0Z0.2", "M4S800", "M8", "G1Z-0.04F10",
            "G91", "G1X1Y0.5", "G1X1", "G1Y-0.5", "G1X-1", "G90", "G1X0Y0"]
    pls = list(clean_program(prog))
    ref = Interpreter()
    before9 = None
    for pl in pls:
        if pl.source == 10:
            before9 = ref.copy()
        ref.execute(pl.text, pl.source)
    assert before9 is not None
    j = JobJournal(tmp_path, header={"sha256": "x"}, interpreter=Interpreter())
    for pl in pls[:11]:
        j.on_sent(pl)
        j.on_ack(pl, True, None)
    j.close()
    s = read_journal(tmp_path)
    start10 = before9.position
    # stopped a third of the way along line 10 (G91 X1 inch)
    mpos = (start10[0] + 25.4 / 3, start10[1], start10[2])
    wcs = {"G54": (0.0, 0.0, 0.0)}
    p = plan_resume(pls, s, mpos, wcs=wcs, safe_z=5.0, z_max=0.0, plunge_feed=200.0)
    assert p.start_line == 10 and p.reentry
    after = _replay_prelude(p, {"G54": before9.wcs["G54"]}, mpos)
    assert after.state == before9.state                      # units G20, G91, M4 S800, M8, F10 ...
    assert after.position == pytest.approx(start10, abs=1e-6)   # back at the start of line 10
    assert after.wco() == pytest.approx(before9.wco(), abs=1e-6)  # G54 + G92 as before
    # and the rest of the program then goes exactly where it went the first time
    for pl in pls[9:]:
        after.execute(pl.text, pl.source)
    assert after.position == pytest.approx(ref.position, abs=1e-6)
