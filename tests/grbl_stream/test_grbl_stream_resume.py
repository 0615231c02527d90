"""Crash and resume: kill a real `cellctl stream` process mid-job (SIGKILL), resume from the journal,
and check the executed log — every program line exactly once, apart from the documented re-entry moves."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections import Counter
from pathlib import Path

from cellctl.gcode import Interpreter

from .conftest import CELLCTL, ROOT, cellctl_stream, controller, zigzag


# Moves are matched at 0.001 mm, the machine's own resolution (status reports carry 3 decimals): the
# programs' coordinates have at most 3 decimals, so rounding both sides to 3 compares them within 0.001 mm.
# A re-run line starts exactly at its start (docs/grbl.md "Resume policy"), so no looser match is needed.
def _key(p) -> tuple[float, ...]:
    return tuple(round(v, 3) for v in p)


def motion_pairs(lines: list[str]) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
    it = Interpreter()
    out = []
    for n, text in enumerate(lines, 1):
        for b in it.execute(text, n):
            if b.is_motion:
                out.append((_key(b.start), _key(b.end)))
    return out


def executed_pairs(records: list[dict]) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
    return [(_key(r["start"]), _key(r["end"])) for r in records if r["mode"] != "G4"]


def journal_acks(journal: Path) -> int:
    try:
        return (journal / "journal.log").read_text().count("\nA ")
    except OSError:
        return 0


def check_exactly_once(executed: list, expected: list, max_extra: int) -> list:
    want = Counter(expected)
    assert all(c == 1 for c in want.values()), "test program must have unique moves"
    got = Counter(p for p in executed if p in want)
    assert got == want, f"missing {sorted(set(want) - set(got))[:3]} twice {[p for p, c in got.items() if c > 1][:3]}"
    # program order is kept
    order = [p for p in executed if p in want]
    assert order == expected
    extra = [p for p in executed if p not in want]
    assert len(extra) <= max_extra, extra
    return extra


def test_sigkill_the_streaming_process_then_resume_runs_each_line_once(sim_factory, tmp_path: Path) -> None:
    sim = sim_factory(time_scale=12.0)
    prog = zigzag(3000, feed=3000.0, step=1.0)
    f = tmp_path / "job.nc"
    f.write_text("\n".join(prog) + "\n")
    journal = tmp_path / "journal"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(CELLCTL + ["stream", str(f), "--port", sim.path,
                                       "--journal", str(journal), "--quiet"], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while journal_acks(journal) < 1000 and time.monotonic() < deadline:
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
            time.sleep(0.05)
        assert journal_acks(journal) >= 1000
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert len(sim.executed) < len(motion_pairs(prog)) - 200        # really killed mid-job
    rep = tmp_path / "resume.json"
    r = cellctl_stream(str(f), "--port", sim.path, "--journal", str(journal), "--resume", "--report", str(rep))
    assert r.returncode == 0, r.stderr
    data = json.loads(rep.read_text())
    assert data["job_state"] == "finished" and data["resumed_from"] > 1000
    assert "resuming at line" in r.stderr
    check_exactly_once(executed_pairs(sim.executed), motion_pairs(prog), max_extra=0)
    # a second resume has nothing left to do
    r2 = cellctl_stream(str(f), "--port", sim.path, "--journal", str(journal), "--resume")
    assert r2.returncode != 0 and "already finished" in r2.stderr


def test_controller_reset_mid_job_then_unlock_and_resume_with_reentry(sim_factory, tmp_path: Path) -> None:
    sim = sim_factory(time_scale=50.0, faults={"reset_at_line": 100})
    # a raster: 150 mm passes and 1 mm step-overs (the reset lands inside a line or on a corner)
    prog = ["G21G90G94", "G10L2P1X-190Y-190Z-10", "G0Z1", "G0X0Y0", "G1Z-1F6000"]
    for i in range(1, 125):
        prog += [f"G1X{150 if i % 2 else 0}", f"G1Y{i}"]
    f = tmp_path / "job.nc"
    f.write_text("\n".join(prog) + "\n")
    journal = tmp_path / "journal"
    r = cellctl_stream(str(f), "--port", sim.path, "--journal", str(journal), "--quiet")
    assert r.returncode != 0 and "ALARM:3" in r.stderr
    with controller(sim.path) as ctl:                      # the operator unlocks ($X)
        ctl.unlock().result(5)
        ctl.wait(lambda s: s.state == "Idle", 20)
    rep = tmp_path / "resume.json"
    r = cellctl_stream(str(f), "--port", sim.path, "--journal", str(journal), "--resume", "--report", str(rep))
    assert r.returncode == 0, r.stderr
    data = json.loads(rep.read_text())
    assert data["job_state"] == "finished" and "re-running" in data["resume_reason"]
    near = [r for r in sim.executed if r.get("partial")]
    why = f"resume: {data['resume_reason']}; prelude {data['prelude']}; partial blocks {near}"
    expected = motion_pairs(prog)
    executed = executed_pairs(sim.executed)
    try:
        extra = check_exactly_once(executed, expected, max_extra=4)
    except AssertionError as err:
        raise AssertionError(f"{err}; {why}") from None
    # every block the reset cut short is run again, in full, after it: never counted as done
    by_start = {a: (a, b) for a, b in expected}
    records = [r for r in sim.executed if r["mode"] != "G4"]
    for i, rec in enumerate(records):
        if rec.get("partial") and _key(rec["end"]) != _key(rec["start"]):
            line = by_start.get(_key(rec["start"]))
            assert line is not None, f"partial block {rec} starts at no program line's start; {why}"
            assert line in executed[i + 1:], f"partial block {rec}: its line {line} was not run again; {why}"
    moves = [p for p in data["prelude"] if p.startswith("G53")]
    if any(p.startswith("G53G0Z") for p in moves):                  # stopped inside a line: re-entry
        # the extras: the line cut short by the reset, and the re-entry moves (up, across, down)
        assert 3 <= len(extra) <= 4, (extra, why)
    elif moves:                        # stopped just past the line's start: one feed move back to it
        assert moves[0].startswith("G53G1X") and len(extra) == 2, (extra, why)
    else:                                                           # stopped at a line's start: no move
        assert len(extra) <= 1, (extra, why)
