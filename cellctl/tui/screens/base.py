"""What every screen shares: the status line (machine, alarm advice), the stage progress bar, the footer."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from textual.app import ComposeResult
from textual.containers import Horizontal
from textual.screen import Screen
from textual.widgets import DataTable, Footer, Header, ProgressBar

from cellctl.machine import MachineSnapshot
from cellctl.tui.panels import LiveText
from cellctl.tui.safety import alarm_advice

if TYPE_CHECKING:
    from cellctl.tui.app import CellApp


def table(columns: tuple[str, ...], **kw: Any) -> DataTable[Any]:
    """A DataTable with its columns from the start (a screen may render before it is mounted)."""
    t: DataTable[Any] = DataTable(**kw)
    t.add_columns(*columns)
    return t


class StatusLine(LiveText):
    """Machine state, link, job, interlock; the alarm in words with the action to take."""

    DEFAULT_CSS = """
    StatusLine { height: auto; padding: 0 1; background: $boost; }
    StatusLine.-alarm { background: $error 40%; }
    """

    def show(self, kind: str, snap: MachineSnapshot | None, locked: str | None, message: str) -> None:
        if snap is None:
            head = "no machine"
            advice = ""
        else:
            head = (f"{kind} [b]{snap.state}[/b]  link {snap.link}  job {snap.job}  "
                    f"line {snap.line}/{snap.lines_total}")
            advice = alarm_advice(snap, grbl=kind == "GRBL")
        lines = [head]
        if advice:
            lines.append(f"[b]{advice}[/b]")
        elif locked:
            lines.append(f"[b]{locked}[/b]")
        if message:
            lines.append(message)
        self.set_class(bool(advice or locked), "-alarm")
        self.put("\n".join(lines))


class RunBar(Horizontal):
    """The running stage: its name, a progress bar and the latest message; c cancels."""

    DEFAULT_CSS = """
    RunBar { height: 1; padding: 0 1; display: none; }
    RunBar.-running { display: block; }
    RunBar ProgressBar { width: 40; }
    RunBar Static { width: 1fr; }
    """

    def compose(self) -> ComposeResult:
        yield ProgressBar(total=100, show_eta=False)
        yield LiveText()

    def show(self, run: Any | None) -> None:
        self.set_class(run is not None, "-running")
        if run is None:
            return
        bar = self.query_one(ProgressBar)
        if run.fraction is None:
            if bar.total is not None:
                bar.update(total=None)
        elif bar.total != 100 or bar.progress != 100.0 * run.fraction:
            bar.update(total=100, progress=100.0 * run.fraction)
        self.query_one(LiveText).put(f"{run.label}: {run.message}  (c cancels)")


class CellScreen(Screen[None]):
    """A screen of the cell: subclasses yield their body from :meth:`body` and render in :meth:`refresh_view`."""

    @property
    def cell(self) -> CellApp:
        return self.app  # type: ignore[return-value]

    def compose(self) -> ComposeResult:
        yield Header(show_clock=False)
        yield StatusLine()
        yield RunBar()
        yield from self.body()
        yield Footer()

    def body(self) -> ComposeResult:
        yield from ()

    def composed(self) -> bool:
        """True once the screen's widgets exist (a screen may be asked to render before)."""
        return bool(self.query(StatusLine))

    def on_screen_resume(self) -> None:
        if self.composed():
            self.tick(self.cell.fresh_snapshot())   # not the last tick's: it may not have come yet
            self.refresh_view()

    def tick(self, snap: MachineSnapshot | None) -> None:
        """Called at the app's refresh rate while this screen is shown."""
        app = self.cell
        if not self.composed():
            return
        self.query_one(StatusLine).show(app.kind, snap, app.interlock.why_locked(), app.message)
        self.query_one(RunBar).show(app.stage_run)
        self.on_tick(snap)

    def on_tick(self, snap: MachineSnapshot | None) -> None:
        """Per-screen live parts (the Cut screen's machine panel)."""

    def refresh_view(self) -> None:
        """Re-read the job (after a stage finished, an edit, a screen switch)."""
