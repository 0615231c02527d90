"""Job screen: the stage graph with each stage's state and key figures; run next, run all, rerun, edit."""

from __future__ import annotations

from typing import Any

from textual.app import ComposeResult
from textual.binding import Binding
from textual.widgets import DataTable, Static

from cellctl.tui.dialogs import ParamForm
from cellctl.tui.screens.base import CellScreen, table

STATE_MARK = {"fresh": "[green]● fresh[/]", "stale": "[yellow]◐ stale[/]", "failed": "[red]✗ failed[/]",
              "never": "[dim]○ never[/]", "running": "[cyan]▶ running[/]"}


def figures_text(figures: dict[str, Any], limit: int = 4) -> str:
    """The first few key figures of a stage, compact (floats to 4 significant digits)."""
    out = []
    for k, v in list(figures.items())[:limit]:
        if isinstance(v, float):
            v = f"{v:.4g}"
        elif isinstance(v, (list, dict)):
            continue
        out.append(f"{k} {v}")
    return "  ".join(out)


class JobScreen(CellScreen):
    BINDINGS = [
        Binding("n", "run('next')", "run next"),
        Binding("e", "run('all')", "run to end"),
        Binding("f", "run('rerun')", "rerun stage"),
        Binding("p", "params", "parameters"),
        Binding("o", "new_job", "new job"),
    ]

    def body(self) -> ComposeResult:
        yield Static(id="job-title")
        yield table(("stage", "state", "key figures", "time"), id="stages", cursor_type="row", zebra_stripes=True)
        yield Static(id="stage-error")

    def on_mount(self) -> None:
        self.refresh_view()

    _ticks = 0

    def on_tick(self, snap: object) -> None:
        """While a run is on, the stage graph is re-read about once a second (a stage shows 'running')."""
        self._ticks += 1
        if self.cell.stage_run is not None and self._ticks % max(1, round(self.cell.refresh_hz)) == 0:
            self.refresh_view()

    def _selected(self) -> str | None:
        job = self.cell.job
        if job is None:
            return None
        table = self.query_one("#stages", DataTable)
        states = job.status()
        return states[table.cursor_row].name if 0 <= table.cursor_row < len(states) else None

    def refresh_view(self) -> None:
        job = self.cell.job
        title = self.query_one("#job-title", Static)
        table = self.query_one("#stages", DataTable)
        if job is None:
            title.update("no job open — o makes a new one (or start with cellctl tui JOB, cellctl tui --sim)")
            return
        title.update(f"job [b]{job.root}[/b]")
        row = table.cursor_row
        table.clear()
        errors = []
        for st in job.status():
            t = "—" if st.duration_s is None else f"{st.duration_s:.1f} s"
            table.add_row(st.name, STATE_MARK.get(st.state, st.state), figures_text(st.figures), t, key=st.name)
            if st.error:
                errors.append(f"{st.name}: {st.error}")
        table.move_cursor(row=max(row, 0))
        self.query_one("#stage-error", Static).update("\n".join(errors))

    def action_run(self, kind: str) -> None:
        stage = self._selected() if kind == "rerun" else None
        label = {"next": "run next stage", "all": "run to the end", "rerun": f"rerun {stage}"}[kind]
        ops = self.cell.ops
        self.cell.start_work(label, lambda progress, cancel: ops.run_stages(kind, stage, progress, cancel),
                             done=lambda states: f"{label}: done ({', '.join(f'{s.name} {s.state}' for s in states)})")

    def action_new_job(self) -> None:
        self.cell.offer_new_job()

    def action_params(self) -> None:
        stage = self._selected()
        if stage is None:
            return
        if not self.cell.job.param_specs(stage):  # type: ignore[union-attr]
            self.cell.say(f"{stage} has no parameters")
            return

        def closed(changed: bool | None) -> None:
            if changed:
                self.cell.say(f"{stage} parameters changed: the stage and those after it are stale")
            self.refresh_view()

        self.app.push_screen(ParamForm(self.cell.job, stage), closed)
