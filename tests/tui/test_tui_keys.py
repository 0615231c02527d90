"""Every documented key does what the documentation says (a recording controller, fixed data).

The keys are read from ``cellctl tui``'s own help text, so a key documented but not bound (or bound to
the wrong intent) fails here. The flows against the simulators are in test_tui_cut_*.py and test_tui_cell.py.
"""

from __future__ import annotations

import re
from pathlib import Path

import cellctl.commands.tui as tui_cmd
from cellctl.machine import MachineSnapshot
from cellctl.tui import CellApp
from tests.tui.fakecell import FakeCellJob
from tests.tui.fakemachine import ALARMED, RecordingController
from tests.tui.tuikit import until

IDLE = MachineSnapshot(link="connected", state="Idle", job="none", mpos=(-100.0, -100.0, -50.0),
                       wpos=(100.0, 100.0, -40.0), version="1.1h")


def _app(tmp_path: Path, snap: MachineSnapshot = IDLE) -> tuple[CellApp, RecordingController, FakeCellJob]:
    ctl = RecordingController(snap)
    job = FakeCellJob(tmp_path / "job")
    app = CellApp(ctl, job=job, connect=False, first_screen="cut")  # type: ignore[arg-type]
    app.connected = True
    return app, ctl, job


def test_every_key_in_the_help_is_bound() -> None:
    """The help names each key; each is bound on the app or on the screen the help puts it."""
    from cellctl.tui.screens import SCREENS

    doc = tui_cmd.__doc__ or ""
    bound = {b.key for b in CellApp.BINDINGS}
    for _, (_, cls) in SCREENS.items():
        bound |= {k for b in cls.BINDINGS for k in b.key.split(",")}
    documented = {"space", "ctrl+x", "x", "r", "a", "c", "q", "n", "e", "f", "p", "t", "d", "s", "j", "k",
                  "h", "u", "0", "left", "right", "up", "down", "pageup", "pagedown", "plus", "minus",
                  "o", "g", *"123456"}
    for key in ("space", "ctrl+x", "PgUp", "PgDn", "arrows", "1-6"):
        assert key in doc
    for word in re.findall(r"(?<![\w+-])([a-z0-9])(?= [a-z])", doc):
        assert word in bound, f"documented key {word!r} is not bound"
    assert documented <= bound


async def test_cut_screen_keys_send_their_intents(tmp_path: Path) -> None:
    app, ctl, _ = _app(tmp_path)
    async with app.run_test() as pilot:
        await pilot.pause(0.1)
        await pilot.press("left", "right", "up", "down", "pageup", "pagedown")
        jogs = [a for n, a in ctl.calls if n == "jog"]
        assert [j[:3] for j in jogs] == [(-1, 0, 0), (1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
        assert all(j[3] == 500.0 for j in jogs)            # the jog feed, mm/min
        await pilot.press("j", "left")                     # 1 -> 10 mm
        await pilot.press("j", "left")                     # 10 -> 0.1 mm
        assert [a[0] for n, a in ctl.calls if n == "jog"][-2:] == [-10.0, -0.1]
        await pilot.press("k")
        assert ctl.names()[-1] == "jog_cancel"
        await pilot.press("plus", "minus", "0")
        assert [a for n, a in ctl.calls if n == "override"] == [("feed", 110), ("feed", 90), ("feed", 100)]
        await pilot.press("h")
        assert ctl.names()[-1] == "home"
        for key, intent in (("space", "hold"), ("ctrl+x", "reset"), ("x", "stop"), ("r", "resume")):
            await pilot.press(key)
            assert ctl.names()[-1] == intent, key


async def test_jog_outside_the_envelope_is_refused(tmp_path: Path) -> None:
    edge = MachineSnapshot(link="connected", state="Idle", mpos=(-0.5, -100.0, -50.0), version="1.1h")
    app, ctl, _ = _app(tmp_path, edge)
    async with app.run_test() as pilot:
        await pilot.pause(0.1)
        await pilot.press("right")                         # X -0.5 + 1 = +0.5 > 0: outside
        assert "leave the envelope" in app.message and "jog" not in ctl.names()
        await pilot.press("j", "j", "left")                # 0.1 mm step
        assert ctl.calls[-1] == ("jog", (-0.1, 0.0, 0.0, 500.0))


async def test_after_an_alarm_nothing_moves_until_rearm(tmp_path: Path) -> None:
    app, ctl, _ = _app(tmp_path, ALARMED)
    async with app.run_test() as pilot:
        await pilot.pause(0.4)
        await pilot.press("left", "h", "r", "s", "d")
        assert not {"jog", "home", "resume", "start"} & set(ctl.names())
        assert "re-arm (a)" in app.message
        await pilot.press("u")                             # u is re-arm's other name on the Cut screen
        assert "unlock" in ctl.names()
        ctl.snap = IDLE
        await pilot.pause(0.4)
        await pilot.press("left")
        assert ctl.names()[-1] == "jog"


async def test_screen_keys_and_job_keys(tmp_path: Path) -> None:
    app, ctl, job = _app(tmp_path)
    async with app.run_test() as pilot:
        for key, name in zip("123456", ("Job", "Capture", "Model", "Flatten", "Toolpath", "Cut")):
            await pilot.press(key)
            assert type(app.screen).__name__ == f"{name}Screen"
        await pilot.press("2", "t")                        # exclude the first frame
        assert job.frames()[0].excluded and job.status()[1].state == "stale"
        await pilot.press("t")
        assert not job.frames()[0].excluded
        await pilot.press("1", "e")                        # run to the end: calibrate .. cam again
        await until(pilot, lambda: app.stage_run is None and "done" in app.message, what="run to end")
        assert all(s.state == "fresh" for s in job.status()[:6])
        await pilot.press("down", "down", "down", "down", "f")   # rerun flatten
        await until(pilot, lambda: "rerun flatten: done" in app.message, what="rerun")
        await pilot.press("n")                             # nothing stale: says so
        await until(pilot, lambda: "every stage up to cam is fresh" in app.message)


async def test_stage_run_cancelled_leaves_the_job_as_before(tmp_path: Path) -> None:
    """Table 2 fills in while flatten runs (from its progress events); c cancels it."""
    ctl = RecordingController(IDLE)
    job = FakeCellJob(tmp_path / "job", fresh_until="model", step_s=0.5, steps=20)
    app = CellApp(ctl, job=job, connect=False)  # type: ignore[arg-type]
    async with app.run_test() as pilot:
        await pilot.press("n", "4")                        # run next (flatten), watch the Flatten screen
        table = app.screen.query_one("#table2")
        await until(pilot, lambda: table.row_count >= 2, what="two live Table 2 rows")
        assert app.stage_run is not None and "flatten" in app.stage_run.message
        assert [table.get_row_at(i)[0] for i in range(2)] == ["initial", "1"]
        await pilot.press("c")
        await until(pilot, lambda: app.stage_run is None, what="cancelled")
        assert "cancelled" in app.message
    assert job.status()[4].state == "never" and not (tmp_path / "job" / "flatten").exists()
    assert not list((tmp_path / "job").glob(".*staging"))


async def test_a_parameter_is_refused_at_the_field(tmp_path: Path) -> None:
    app, ctl, job = _app(tmp_path)
    async with app.run_test() as pilot:
        await pilot.press("1", "down", "down", "down", "down", "p")
        field = app.screen.query_one("#param-max_iter")
        field.focus()
        field.value = ""
        await pilot.press(*"600", "enter")                 # above the spec's maximum: the UI refuses it
        await pilot.pause(0.1)
        reason = str(app.screen.query_one("#reason-max_iter").render())
        assert "above the maximum 500" in reason and job.params("flatten")["max_iter"] == 30
        field.value = ""
        await pilot.press("1", "3", "enter")               # the job's own rule refuses it (ParamError)
        await pilot.pause(0.1)
        assert "unlucky" in str(app.screen.query_one("#reason-max_iter").render())
        assert job.params("flatten")["max_iter"] == 30 and job.status()[4].state == "fresh"
        field.value = ""
        await pilot.press("4", "0", "enter")
        await pilot.pause(0.1)
        assert job.params("flatten")["max_iter"] == 40 and job.status()[4].state == "stale"
        await pilot.press("escape")
        assert type(app.screen).__name__ == "JobScreen"
