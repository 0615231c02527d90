"""The cut stage on the GRBL simulator (a real pty): dry run first, the cut only with --cut and
only once, a changed program gets a new dry run, the pattern placed on the sheet; the executed-
block log of the simulator is the ground truth."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from cellctl.cam.tolerances import Tolerances
from cellctl.cell import open_job
from cellctl.profile import load_profile

from .reportcheck import check_report
from .conftest import CELLCTL, TABLE, cellctl, executed_moves, grbl_sim, program_ends, program_path, states

ORIGIN = load_profile(TABLE).work_origin


def same(got, want, tol: float = 0.002) -> bool:  # type: ignore[no-untyped-def]
    return len(got) == len(want) and bool(np.all(np.abs(np.asarray(got) - np.asarray(want)) <= tol))


@pytest.mark.slow
def test_dry_run_then_cut_once_and_a_changed_program_is_dry_run_again(job: Path, tmp_path: Path) -> None:
    with grbl_sim(tmp_path) as (tty, log):
        j = open_job(job)
        j.set_param("cut", "port", str(tty))
        j.set_param("cut", "executed_log", str(log))
        jogged = len(executed_moves(log))
        cellctl("run", job, "--quiet")
        dry = json.loads((job / "cut" / "dry-run.json").read_text())
        from drivers.grbl.program import program_checksum

        assert dry["passed"] and dry["sha256"] == program_checksum(job / "cam" / "pattern.nc")
        assert len(executed_moves(log)) == jogged                        # check mode moved nothing
        assert open_job(job).status()[-1].figures["mode"] == "dry-run"
        cellctl("run", job, "--cut", "--quiet")
        want = program_ends(job / "cam" / "pattern.nc", ORIGIN)
        moves = executed_moves(log)
        assert same(moves[jogged:], want), "the executed blocks are not the program's"
        out = cellctl("run", job, "--cut")                              # fresh: not cut twice
        assert "cut: fresh, skipped" in out.stderr
        assert len(executed_moves(log)) == len(moves)
        # the program changes (kerf): cam reruns, and the cut needs a new dry run before it cuts
        j.set_param("cam", "kerf", "1.0")
        assert states(job)["cut"] == "stale"
        cellctl("run", job, "--cut", "--quiet")
        dry2 = json.loads((job / "cut" / "dry-run.json").read_text())
        assert dry2["sha256"] == program_checksum(job / "cam" / "pattern.nc") != dry["sha256"]
        want2 = program_ends(job / "cam" / "pattern.nc", ORIGIN, start=moves[-1])
        moves2 = executed_moves(log)
        assert same(moves2[len(moves):], want2)
        cellctl("run", job, "--cut", "--quiet")                          # done: the journal says finished
        assert len(executed_moves(log)) == len(moves2)
        cellctl("run", job, "--cut", "--force", "cut", "--quiet")       # the operator asks for another sheet
        assert len(executed_moves(log)) == len(moves2) + len(want2)
    # placed on the sheet: the whole cut path (arcs sampled: they reach past their end points)
    # keeps the 10 mm margin, and the kerf-offset outline is moved to the corner
    cam = json.loads((job / "cam" / "cam.json").read_text())["placement"]
    x0, y0, x1, y1 = cam["sheet"]
    j = open_job(job)
    margin, lead = j.params("cam")["margin"], j.params("cam")["lead_length"]
    assert (margin, lead) == (10.0, 2.0)
    xy = program_path(job / "cam" / "pattern.nc", ORIGIN, start=moves[-1]) - np.asarray(ORIGIN[:2])
    tol = 0.003                                                  # the program's 3-decimal coordinates
    assert xy.min(0)[0] >= x0 + margin - tol and xy.min(0)[1] >= y0 + margin - tol
    assert xy.max(0)[0] <= x1 - margin + tol and xy.max(0)[1] <= y1 - margin + tol
    # moved to the corner, not left where it was: the kerf-offset outline sits the lead's reach in from the
    # margin (a quarter-circle lead of radius 2 mm starts its chord, 2 * sqrt(2) mm, from the contour),
    # to CAM's curve tolerance (a dense outline polyline is cut as biarcs within it)
    fit = Tolerances().chord
    assert np.all(xy.min(0) <= np.array([x0, y0]) + margin + lead * np.sqrt(2) + fit + tol)
    sections = check_report(job, executed=True)                  # `cellctl run` wrote the report
    text = sections["executed"]["text"]
    assert "executed-block log" in text
    assert float(text.split("the farthest lies ")[1].split(" mm")[0]) <= 0.002   # the cut followed the plan


@pytest.mark.slow
def test_a_cut_killed_midway_resumes_exactly_once(job: Path, tmp_path: Path) -> None:
    with grbl_sim(tmp_path, time_scale=5.0) as (tty, log):
        j = open_job(job)
        j.set_param("cut", "port", str(tty))
        cellctl("run", job, "--quiet")                                  # the dry run
        jogged = len(executed_moves(log))
        proc = subprocess.Popen([*CELLCTL, "run", str(job), "--cut", "--quiet"], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        journal = job / "cut-journal" / "journal.log"
        t0 = time.monotonic()
        while not (journal.is_file() and journal.read_text().count("\nA ") >= 40):   # 40 lines acknowledged
            assert proc.poll() is None and time.monotonic() - t0 < 120, "the cut ended before it was killed"
            time.sleep(0.02)
        proc.kill()
        proc.wait(10)
        assert sum(1 for x in journal.read_text().splitlines() if x.startswith("A ")) < 200
        assert states(job)["cut"] == "fresh"                          # the dry run's record, untouched
        assert (job / "cut-journal" / "journal.log").is_file()
        time.sleep(1.0)
        cellctl("run", job, "--cut", "--quiet", timeout=600)
        fig = open_job(job).status()[-1].figures
        assert fig["mode"] == "cut" and fig["resumed"] is True and fig["cut"] == "finished"
        want = program_ends(job / "cam" / "pattern.nc", ORIGIN)
        moves = executed_moves(log)[jogged:]
        # every programmed end point reached; none of the cut repeated beyond one re-entry
        got = np.asarray(moves)
        for p in want:
            assert np.min(np.max(np.abs(got - np.asarray(p)), axis=1)) <= 0.002, f"never reached {p}"
        assert len(moves) <= len(want) + 4, f"{len(moves)} moves for {len(want)} programmed: something ran twice"
        cellctl("run", job, "--cut", "--quiet")
        assert len(executed_moves(log)) == jogged + len(moves)          # and never again


@pytest.mark.slow
def test_the_job_on_the_modbus_cutter(job: Path, tmp_path: Path) -> None:
    from cellctl.demo_steps import compare, modbus_simulator

    from .conftest import MODBUS_TABLE

    (job / "machine.toml").write_bytes(MODBUS_TABLE.read_bytes())   # another machine: cam and cut rerun
    st = states(job)
    assert st["flatten"] == "fresh" and st["cam"] == "stale"
    with modbus_simulator(tmp_path) as (url, log, origin):
        j = open_job(job)
        j.set_param("cut", "port", url)
        j.set_param("cut", "executed_log", str(log))
        cellctl("run", job, "--cut", "--quiet")
    fig = open_job(job).status()[-1].figures
    assert fig["controller"] == "modbus" and fig["mode"] == "cut" and fig["cut"] == "finished"
    assert "modbus" in fig["dry_run"]
    compare(job / "cut" / "executed.jsonl", job / "cam" / "pattern.nc", origin, start=(0.0, 0.0, 0.0))
    text = check_report(job, executed=True)["executed"]["text"]
    assert float(text.split("the farthest lies ")[1].split(" mm")[0]) <= 0.002
