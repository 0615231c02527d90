"""Shared helpers of the TUI tests: waiting in a Pilot, an app over a real simulator."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cellctl.machine.factory import open_backend
from cellctl.machine import MachineController
from cellctl.profile import load_profile
from cellctl.tui import CellApp

#: fast axes for the GRBL simulator (mm/min, mm/s^2)
FAST = {110: 6000.0, 111: 6000.0, 112: 6000.0, 120: 1000.0, 121: 1000.0, 122: 1000.0}


async def until(pilot: Any, predicate: Callable[[], Any], timeout: float = 20.0, what: str = "condition") -> None:
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while not predicate():
        assert loop.time() < end, f"{what} not reached within {timeout} s"
        await pilot.pause(0.05)


def machine_app(url: str, program: Path | None = None, job: Any = None, kind: str = "GRBL", **kw: Any
                ) -> tuple[CellApp, MachineController]:
    """A CellApp over a real backend at ``url`` (GRBL pty path or Modbus tcp:// URL)."""
    profile = load_profile()
    ctl = MachineController(open_backend(profile, url=url))
    app = CellApp(ctl, job=job, program=program, profile=profile, kind=kind, **kw)
    return app, ctl


def status_text(app: CellApp) -> str:
    from cellctl.tui.screens.base import StatusLine

    return str(app.screen.query_one(StatusLine).render())


async def dry_run_then_cut(pilot: Any, app: CellApp, ctl: MachineController, passed: str = "passed") -> None:
    """Connected and Idle -> `d` (dry run) until its message says ``passed`` -> `s`, `y` (confirm) until Run."""
    await until(pilot, lambda: app.connected and ctl.snapshot().state == "Idle")
    await pilot.press("d")
    await until(pilot, lambda: passed in app.message, what="dry run")
    await pilot.press("s", "y")
    await until(pilot, lambda: ctl.snapshot().state == "Run", what="running")
