"""``cellctl.job.runner.run_stream`` as the cell job and the terminal UI call it: with the caller's own open
controller (left open and usable afterwards), snapshots while it runs, the same report keys for a GRBL
controller and a Modbus cutter, and a report even when the job fails before its first block.
Ground truth: the simulators' executed-block logs against the G-code interpreter. Lengths mm."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from cellctl.errors import ConfigError, EnvelopeError, LinkLost
from cellctl.gcode import Interpreter
from cellctl.job.runner import StreamOptions, run_stream
from cellctl.machine import JOB_FINISHED, MachineController
from cellctl.machine.factory import open_backend
from cellctl.profile import load_profile
from simulators.grbl.testing import running_simulator

ROOT = Path(__file__).resolve().parents[2]
FAST = {110: 20000.0, 111: 20000.0, 112: 20000.0, 120: 3000.0, 121: 3000.0, 122: 3000.0}
JOB = "G21 G90 G94 G54\nG10 L2 P1 X-200 Y-200 Z-10\nG0 Z2\nG0 X10 Y10\nG1 Z-1 F600\nG1 X40 F3000\n" \
      "G2 X60 Y30 I0 J20\nG1 Y50\nG0 Z2\nG0 X0 Y0\n"
#: keys every report has, whichever kind of machine ran the job
COMMON = {"program", "sha256", "controller", "port", "link", "lines_total", "lines_sent", "lines_acked", "check",
          "check_kind", "job_state", "errors", "alarms", "events", "duration_s", "bytes_sent", "mean_lines_per_s",
          "message", "last_line", "final_state", "mpos", "firmware", "preflight", "estimate_s"}


def moves(text: str) -> list[tuple[str, tuple[float, ...]]]:
    it = Interpreter()
    return [(b.mode, tuple(round(v, 3) for v in b.end)) for n, line in enumerate(text.splitlines(), 1)
            for b in it.execute(line, n) if b.kind in ("rapid", "line", "arc")]


def logged(records: list[dict]) -> list[tuple[str, tuple[float, ...]]]:
    return [(r["mode"], tuple(round(v, 3) for v in r["end"])) for r in records if r["mode"] != "G4"]


@pytest.mark.parametrize("kind", ["grbl", "modbus"])
def test_run_stream_on_the_callers_controller(modbus_sim, tmp_path, kind: str) -> None:
    prog = tmp_path / "job.nc"
    prog.write_text(JOB)
    profile = load_profile()
    with running_simulator(time_scale=50.0, settings=dict(FAST)) as gsim:
        msim = modbus_sim("tcp", time_scale=100.0)
        url = gsim.path if kind == "grbl" else msim.url
        sim_log = gsim.executed if kind == "grbl" else msim.executed
        snaps = []
        ctl = MachineController(open_backend(profile, url=url))
        ctl.open()
        try:
            out = run_stream(prog, profile, StreamOptions(report=tmp_path / "R.json"), controller=ctl,
                             on_snapshot=snaps.append)
            assert ctl.is_open and ctl.snapshot().link == "connected"      # the caller's controller stays open
            again = run_stream(prog, profile, StreamOptions(), controller=ctl)   # and can run the next job
        finally:
            ctl.close()
        records = list(gsim.executed if kind == "grbl" else msim.executed)
    assert out.job_state == again.job_state == JOB_FINISHED and out.lines_acked == out.lines_total == 10
    assert out.check_kind is None and out.report["controller"] == kind
    assert snaps and snaps[-1].job == JOB_FINISHED and snaps[-1].progress == 1.0
    assert [s.lines_acked for s in snaps] == sorted(s.lines_acked for s in snaps)
    report = json.loads((tmp_path / "R.json").read_text())
    assert COMMON <= set(report) and report["job_state"] == "finished"
    assert logged(records) == moves(JOB + JOB) and sim_log is not None   # the second run goes on from the first


@pytest.mark.parametrize("kind", ["grbl", "modbus"])
def test_errors_before_the_first_block_are_in_the_report(tmp_path, kind: str) -> None:
    prog = tmp_path / "job.nc"
    prog.write_text(JOB)
    profile = load_profile()
    url = "tcp://127.0.0.1:1" if kind == "modbus" else str(tmp_path / "no-such-port")
    opts = StreamOptions(report=tmp_path / "R.json")
    with pytest.raises(LinkLost if kind == "modbus" else Exception) as err:
        run_stream(prog, profile, opts, backend=open_backend(profile, url=url))
    report = json.loads((tmp_path / "R.json").read_text())
    assert report["job_state"] == "not started" and report["failure"] == str(err.value)
    assert report["controller"] == kind and report["lines_total"] == 10 and report["sha256"]
    with pytest.raises(ConfigError, match="no such G-code file"):
        run_stream(tmp_path / "missing.nc", profile, opts, backend=open_backend(profile, url=url))
    assert "missing.nc: no such G-code file" in json.loads((tmp_path / "R.json").read_text())["failure"]


def test_both_kinds_refuse_a_program_past_the_travel_with_the_same_words_and_exit_code(modbus_sim, tmp_path) -> None:
    prog = tmp_path / "far.nc"
    prog.write_text("G21 G90\nG53 G0 X-10\nG53 G1 X-500 F1000\n")    # machine X -500: past the 200 mm travel
    codes = {}
    with running_simulator(time_scale=50.0) as gsim:
        msim = modbus_sim("tcp")
        for kind, where in (("grbl", ["--port", gsim.path]), ("modbus", ["--modbus", msim.url])):
            r = subprocess.run([sys.executable, "-m", "cellctl.cli", "stream", str(prog), *where, "--quiet",
                                "--report", str(tmp_path / f"{kind}.json")], cwd=ROOT, capture_output=True, text=True,
                               timeout=60)
            codes[kind] = r.returncode
            assert f"far.nc: 1 move(s) leave the machine travel: lines 3 (line 3: X -500.000 < -200.000)" in r.stderr
            assert json.loads((tmp_path / f"{kind}.json").read_text())["job_state"] == "not started"
        assert gsim.executed == [] and msim.executed == []
    assert codes["grbl"] == codes["modbus"] == EnvelopeError.exit_code
