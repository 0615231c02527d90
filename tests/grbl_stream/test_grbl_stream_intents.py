"""Operator intents against the simulator: overrides, jog and jog cancel, profile envelope."""

from __future__ import annotations

import time

from cellctl.machine import JOB_FINISHED, Job
from drivers.grbl.program import clean_program

from .conftest import cellctl_stream, controller, executed_blocks, expected_blocks, zigzag


def test_feed_and_rapid_overrides_reach_the_controller(sim_factory) -> None:
    sim = sim_factory(time_scale=2.0)
    prog = zigzag(200, feed=3000.0, step=1.0)
    with controller(sim.path) as ctl:
        ctl.start(Job(clean_program(prog), len(prog))).result(10)
        ctl.wait(lambda s: s.state == "Run", 30)
        ctl.override("feed", 137).result(5)
        ctl.override("rapid", 25).result(5)
        snap = ctl.wait(lambda s: s.overrides[0] == 137 and s.overrides[1] == 25, 20)
        assert snap.overrides == (137, 25, 100)
        ctl.override("feed", 100).result(5)
        ctl.wait(lambda s: s.overrides[0] == 100, 20)
        done = ctl.wait(lambda s: s.job in ("finished", "error", "alarm", "link lost", "stopped"), 120)
    assert done.job == JOB_FINISHED
    assert executed_blocks(sim.executed) == expected_blocks(prog)    # overrides change speed, never the path


def test_jog_cancel_stops_a_long_jog_short_of_its_target(sim_factory) -> None:
    sim = sim_factory(time_scale=1.0, settings={110: 3000.0, 111: 3000.0, 112: 3000.0, 120: 500.0, 121: 500.0,
                                               122: 500.0})
    with controller(sim.path) as ctl:
        ctl.jog(-150.0, 0.0, 0.0, 3000.0).result(5)
        ctl.wait(lambda s: s.state == "Jog", 20)
        time.sleep(0.3)
        ctl.jog_cancel().result(5)
        snap = ctl.wait(lambda s: s.state == "Idle", 20)
        time.sleep(0.3)
        snap = ctl.wait(lambda s: s.state == "Idle", 5)
    assert snap.mpos is not None and -150.0 + 1.0 < snap.mpos[0] < -1.0       # stopped part-way
    jogs = [r for r in sim.executed if r["mode"] == "$J"]
    assert jogs and jogs[-1].get("partial") is True


def test_machine_profile_envelope_is_used_when_given(sim_factory, tmp_path) -> None:
    sim = sim_factory(time_scale=50.0)
    prof = tmp_path / "small.toml"
    prof.write_text("[envelope]\nx = [-50.0, 0.0]\ny = [-200.0, 0.0]\nz = [-200.0, 0.0]\n")
    prog = zigzag(100)            # machine X reaches -190: inside $130 = 200 but outside the profile's 50 mm
    f = tmp_path / "p.nc"
    f.write_text("\n".join(prog) + "\n")
    r = cellctl_stream(str(f), "--port", sim.path, "--machine", str(prof))
    assert r.returncode != 0 and "travel" in r.stderr and "X -190.000 < -50.000" in r.stderr
    assert sim.executed == []
    r = cellctl_stream(str(f), "--port", sim.path)       # the controller's own $130-$132: fine
    assert r.returncode == 0, r.stderr
