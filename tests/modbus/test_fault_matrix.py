"""The fault matrix for both kinds of machine through the one code path, ``cellctl.job.runner.run_stream``
(what ``cellctl stream`` runs): disconnect, controller reset / stop from elsewhere, alarm, garbled and
dropped bytes, a lost answer. Each run writes its report; a fault that ends the job raises the one
CellError the CLI prints. Ground truth: the G-code interpreter over the program text against each
simulator's executed-block log (nothing lost, nothing run twice). SIGKILL + ``--resume`` for both
kinds: test_mb_stream_cli.py::test_kill_mid_job_then_cli_resume and
tests/grbl_stream/test_grbl_stream_resume.py, through ``cellctl stream`` (the same runner).
Lengths mm, times s."""

from __future__ import annotations

import json
import threading
import time
from dataclasses import replace
from pathlib import Path

import pytest

from cellctl.errors import CellError, ControllerAlarm, DeviceError, GcodeError, LinkLost
from cellctl.gcode import Interpreter
from cellctl.job.journal import read_journal
from cellctl.job.runner import StreamOptions, run_stream
from cellctl.machine.factory import open_backend
from cellctl.profile import Envelope, load_profile
from drivers.modbus.link import ModbusLink
from drivers.modbus.streamer import ModbusStreamer
from simulators.grbl.testing import running_simulator

pytestmark = pytest.mark.slow
FAST = {110: 20000.0, 111: 20000.0, 112: 20000.0, 120: 3000.0, 121: 3000.0, 122: 3000.0}


def zigzag(n: int) -> str:
    """``n`` short cuts in G54 = machine -200, -200, -10 (the default machine profile's work origin)."""
    out = ["G21 G90 G94 G54", "G10 L2 P1 X-200 Y-200 Z-10", "G0 Z1", "G0 X5 Y5", "G1 Z-1 F600"]
    out += [f"G1 X{5 + (k % 2) * 3} Y{5 + 0.25 * (k + 1):.2f} F3000" for k in range(n)]
    return "\n".join(out + ["G0 Z5"]) + "\n"


def digits(n: int) -> str:
    """Lines in which any dropped or garbled byte makes the line invalid (or leaves its value unchanged)."""
    out = ["G21 G90 G94", "G10 L2 P1 X-100 Y-100 Z-10", "G54 G1 Z-1. F3000."]
    out += [f"G1X{i % 10}.Y{(i // 10) % 10}." for i in range(n)]
    return "\n".join(out) + "\n"


def truth(text: str, origin: tuple[float, float, float]) -> list[tuple[int, tuple[float, ...]]]:
    """(line, machine end rounded to 0.001 mm) of every move, from the interpreter over the text."""
    it = Interpreter(wcs={"G54": origin})
    return [(b.line, tuple(round(v, 3) for v in b.end)) for n, line in enumerate(text.splitlines(), 1)
            for b in it.execute(line, n) if b.kind in ("rapid", "line", "arc")]


def executed(records: list[dict], expected: list | None = None) -> list[tuple[int, tuple[float, ...]]]:
    """(line, end) of the moves a simulator logged. The GRBL simulator numbers lines as it received them,
    counting the ``$I``/``$$``/``$#``/``$G`` queries the runner sends before the program: with
    ``expected``, the numbers are shifted so the first move carries its source line."""
    out = [(r["line"], tuple(round(v, 3) for v in r["end"])) for r in records if r["mode"] in ("G0", "G1", "G2", "G3")]
    if expected and out:
        shift = out[0][0] - expected[0][0]
        assert 0 <= shift <= 4, (out[0], expected[0])
        out = [(line - shift, end) for line, end in out]
    return out


def prefix_once(done: list, expected: list, skip_line: int | None = None) -> None:
    """``done`` is the expected blocks in order, each once, up to where the job ended; a stop may cut
    the last one short (same line, other end); ``skip_line`` may be missing (a corrupted line)."""
    want = [b for b in expected if b[0] != skip_line] if skip_line else expected
    k = len(done)
    if k and done[-1] != want[k - 1]:
        assert done[-1][0] == want[k - 1][0], (done[-1], want[k - 1])
        k -= 1
    assert done[:k] == want[:k]


def stream(tmp_path: Path, text: str, url: str, **backend_kw):
    """run_stream with a journal and a report; (outcome or the CellError, report dict)."""
    prog = tmp_path / "job.nc"
    prog.write_text(text)
    profile = load_profile()
    opts = StreamOptions(journal=tmp_path / "job", report=tmp_path / "R.json", estimate=False)
    try:
        result: object = run_stream(prog, profile, opts, backend=open_backend(profile, url=url, **backend_kw))
    except CellError as err:
        result = err
    return result, json.loads((tmp_path / "R.json").read_text())


# ------------------------------------------------------------------------------------------ GRBL
def grbl(tmp_path: Path, **cfg):
    return running_simulator(time_scale=cfg.pop("time_scale", 50.0), settings=dict(FAST),
                             executed_log=str(tmp_path / "executed.jsonl"), **cfg)


def test_grbl_disconnect(tmp_path) -> None:
    text = zigzag(400)
    with grbl(tmp_path, faults={"close_after_lines": 200}) as sim:
        result, report = stream(tmp_path, text, sim.path)
    assert isinstance(result, LinkLost) and report["job_state"] == "link lost"
    assert "--resume --journal" in str(result) and report["failure"] == str(result)
    expected = truth(text, (-200.0, -200.0, -10.0))
    prefix_once(executed(sim.executed, expected), expected)
    assert read_journal(tmp_path / "job").ended == "link lost"


def test_grbl_controller_reset_is_an_alarm(tmp_path) -> None:
    text = zigzag(400)
    with grbl(tmp_path, time_scale=5.0, faults={"reset_at_line": 150}) as sim:
        result, report = stream(tmp_path, text, sim.path)
    assert isinstance(result, (ControllerAlarm, DeviceError)) and report["job_state"] in ("alarm", "error")
    assert [a["code"] for a in report["alarms"]] == [3] and "reset" in report["message"].lower()
    expected = truth(text, (-200.0, -200.0, -10.0))
    done = executed(sim.executed, expected)
    prefix_once(done, expected)
    assert len(done) < 150


@pytest.mark.parametrize("fault", ["drop_byte_at", "garble_byte_at"])
def test_grbl_dropped_or_garbled_byte(tmp_path, fault: str) -> None:
    text = digits(900)
    with grbl(tmp_path, time_scale=20.0, faults={fault: 4000, "garble_mask": 0x40}) as sim:
        result, report = stream(tmp_path, text, sim.path)
    assert sim.faults.fired
    expected = truth(text, (-100.0, -100.0, -10.0))
    if report["job_state"] == "finished":          # the byte hit a real-time '?': everything ran as written
        assert executed(sim.executed, expected) == expected and not isinstance(result, CellError)
    elif report["job_state"] == "alarm":           # 'X' ^ 0x40 = 0x18: a reset in motion, ALARM:3
        assert isinstance(result, ControllerAlarm) and result.code == 3
        prefix_once(executed(sim.executed, expected), expected)
    else:
        assert isinstance(result, GcodeError) and report["job_state"] == "error" and report["errors"], report
        bad = report["errors"][0]["line"]
        done = executed(sim.executed, expected)
        assert bad not in [line for line, _ in done if line <= bad]
        # before the bad line: the program in order, each line once (the reset after the hold may drop
        # what was still planned); lines behind it in the RX buffer may have run before the feed hold
        # landed (the firmware's caveat), so nothing is claimed about those
        prefix_once([b for b in done if b[0] < bad], [b for b in expected if b[0] < bad])


def test_grbl_lost_ok(tmp_path) -> None:
    text = zigzag(400)
    with grbl(tmp_path, faults={"swallow_ok_at_line": 200}) as sim:
        result, report = stream(tmp_path, text, sim.path)
    assert report["job_state"] == "finished" and not isinstance(result, CellError), report.get("failure")
    assert "ok(s) lost" in report["message"] and any("no ok for line" in e for e in report["events"])
    expected = truth(text, (-200.0, -200.0, -10.0))
    assert executed(sim.executed, expected) == expected


# ---------------------------------------------------------------------------------------- Modbus
def test_modbus_disconnect_for_good_is_link_lost_within_the_status_timeout(modbus_sim, tmp_path) -> None:
    sim = modbus_sim("tcp", time_scale=20.0)
    text = zigzag(300)
    stopped: list[float] = []
    killer = threading.Thread(target=lambda: (_wait(lambda: sim.cutter.executed >= 60), sim.stop(),
                                              stopped.append(time.monotonic())), daemon=True)
    killer.start()
    result, report = stream(tmp_path, text, sim.url, status_timeout=1.0)
    noticed = time.monotonic() - stopped[0]
    killer.join(10)
    assert isinstance(result, LinkLost) and report["job_state"] == "link lost", report.get("failure")
    # the link retried for --status-timeout (1 s) instead of the 10 s default before giving up
    assert noticed < 4.0 and "--resume --journal" in str(result)
    prefix_once(executed(sim.executed), truth(text, (-200.0, -200.0, -10.0)))


@pytest.mark.parametrize("mode,fault", [("tcp", {"drop_after_blocks": 40}), ("tcp", {"stall_after_blocks": (30, 1.2)}),
                                        ("rtu", {"corrupt_crc_after_blocks": (20, 3)})],
                         ids=["dropped-connection", "lost-answers", "garbled-bytes"])
def test_modbus_transient_faults_finish_every_block_once(modbus_sim, tmp_path, mode: str, fault: dict) -> None:
    sim = modbus_sim(mode, time_scale=200.0)
    for k, v in fault.items():
        setattr(sim.faults, k, v)
    url = sim.url + ("&timeout=0.3" if "?" in sim.url else "?timeout=0.3")
    text = zigzag(120)
    result, report = stream(tmp_path, text, url)
    assert sim.faults.fired and report["job_state"] == "finished", report.get("failure")
    assert executed(sim.executed) == truth(text, (-200.0, -200.0, -10.0))
    assert sim.cutter.counters.rejected == 0 and report["timeouts"] + report["reconnects"] > 0


def test_modbus_controller_alarm(modbus_sim, tmp_path) -> None:
    small = replace(load_profile(), envelope=Envelope(x=(-100.0, 0.0), y=(-200.0, 0.0), z=(-200.0, 0.0)))
    sim = modbus_sim("tcp", machine=small)               # the controller's envelope: smaller than the profile's
    text = "G21 G90 G54\nG0 X150 Y10\nG1 X20 F2000\nG1 X150\n"
    result, report = stream(tmp_path, text, sim.url)
    assert isinstance(result, ControllerAlarm) and report["job_state"] == "alarm"
    assert report["alarms"] and report["alarms"][0]["text"] == "envelope"
    done = executed(sim.executed)                          # the alarm dropped what was queued: line 3 never ran
    prefix_once(done, truth(text, (-200.0, -200.0, -10.0)))
    assert all(line < 3 for line, _ in done) and sim.cutter.state == "alarm"


def test_modbus_stopped_from_elsewhere(modbus_sim, tmp_path) -> None:
    """The Modbus analogue of a controller reset mid-job: another master (the panel) stops it."""
    sim = modbus_sim("tcp", time_scale=20.0)
    text = zigzag(300)

    def panel_stop() -> None:
        _wait(lambda: sim.cutter.executed >= 50)
        link = ModbusLink(sim.url)
        ModbusStreamer(link, load_regmap_default(), []).command("stop")
        link.close()
    t = threading.Thread(target=panel_stop, daemon=True)
    t.start()
    result, report = stream(tmp_path, text, sim.url)
    t.join(10)
    assert isinstance(result, DeviceError) and report["job_state"] == "stopped", report.get("failure")
    done = executed(sim.executed)
    prefix_once(done, truth(text, (-200.0, -200.0, -10.0)))
    assert 50 <= len(done) < 300


def load_regmap_default():
    from cellctl.modbus_profiles import load_regmap

    return load_regmap()


def _wait(pred, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not pred() and time.monotonic() < deadline:
        time.sleep(0.005)
