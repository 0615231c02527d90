"""SVG snapshots of each screen (pytest-textual-snapshot) with fixed data: the in-test FakeCellJob, a
fixed machine snapshot, no clock, half-block pictures. Update after a deliberate change with
``pytest tests/tui/test_tui_snapshots.py --snapshot-update`` and look at the SVGs."""

from __future__ import annotations

import fcntl
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

from cellctl.tui import CellApp
from tests.tui.fakecell import FakeCellJob
from tests.tui.fakemachine import ALARMED, SNAPSHOT, RecordingController

ROOT = Path("/tmp/cellctl-tui-snapshots/job")   # shown on the Job screen: a fixed path
SIZE = (120, 34)


@pytest.fixture
def app() -> Iterator[CellApp]:
    # the path is fixed (the Job screen shows it): tests in other processes take turns with it
    with open(f"{ROOT.parent}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        shutil.rmtree(ROOT.parent, ignore_errors=True)
        job = FakeCellJob(ROOT)
        app = CellApp(RecordingController(SNAPSHOT), job=job, connect=False)  # type: ignore[arg-type]
        app.connected = True
        yield app


def show(key: str):  # type: ignore[no-untyped-def]
    """Press ``key`` and wait until the screen has settled (its footer keys are laid out)."""

    async def run(pilot) -> None:  # type: ignore[no-untyped-def]
        from textual.widgets import Footer

        await pilot.press(key)
        for _ in range(100):
            await pilot.pause(0.05)
            if pilot.app.screen.query_one(Footer).children:
                break
        await pilot.pause(0.2)

    return run


@pytest.mark.parametrize("key,name", [("1", "job"), ("2", "capture"), ("3", "model"), ("4", "flatten"),
                                      ("5", "toolpath"), ("6", "cut")])
def test_screen(snap_compare, app: CellApp, key: str, name: str) -> None:  # type: ignore[no-untyped-def]
    assert snap_compare(app, terminal_size=SIZE, run_before=show(key))


def test_cut_screen_in_alarm(snap_compare, app: CellApp) -> None:  # type: ignore[no-untyped-def]
    app.controller.snap = ALARMED  # type: ignore[union-attr]
    assert snap_compare(app, terminal_size=SIZE, run_before=show("6"))


def test_parameter_form_with_a_refused_value(snap_compare, app: CellApp) -> None:  # type: ignore[no-untyped-def]
    async def type_bad_value(pilot) -> None:  # type: ignore[no-untyped-def]
        await pilot.press("1", "down", "down", "down", "down", "p")
        await pilot.pause(0.1)
        field = pilot.app.screen.query_one("#param-max_iter")
        field.value = ""
        field.focus()
        await pilot.press(*"600", "enter")
        await pilot.pause(0.1)
        field.blur()

    assert snap_compare(app, press=["_"], terminal_size=SIZE, run_before=type_bad_value)


def test_new_job_form_with_a_refused_field(snap_compare) -> None:  # type: ignore[no-untyped-def]
    app = CellApp(RecordingController(SNAPSHOT), new_job=str(ROOT.parent / "new-part"), connect=False)  # type: ignore[arg-type]
    app.connected = True

    async def type_bad_source(pilot) -> None:  # type: ignore[no-untyped-def]
        await pilot.pause(0.2)
        pilot.app.screen.query_one("#field-source").value = "/nonexistent/photos"
        await pilot.press("ctrl+s")           # refused: the form stays, the bad field has the focus
        await pilot.pause(0.1)
        pilot.app.screen.query_one("#submit").focus()   # the "_" of the snapshot goes to the button

    assert snap_compare(app, press=["_"], terminal_size=SIZE, run_before=type_bad_source)


def test_grab_form(snap_compare, app: CellApp) -> None:  # type: ignore[no-untyped-def]
    async def open_form(pilot) -> None:  # type: ignore[no-untyped-def]
        await show("2")(pilot)
        await pilot.press("g")
        await pilot.pause(0.2)
        pilot.app.screen.query_one("#field-interval").value = "-1"
        pilot.app.screen.query_one("#submit").focus()
        await pilot.pause(0.1)

    assert snap_compare(app, press=["_"], terminal_size=SIZE, run_before=open_form)
