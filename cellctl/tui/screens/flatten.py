"""Flatten screen: Table 2 per iteration (live while the solver runs), the pattern coloured by
distortion, and where the stretch limit is exceeded."""

from __future__ import annotations

from typing import Any

from PIL import Image
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import DataTable, Static

from cellctl.tui.operations import find_artefact
from cellctl.tui.pictures import Picture
from cellctl.tui.screens.base import CellScreen, table
from cellctl.tui.screens.reports import stage_report

TABLE2_COLUMNS = ("iteration", "dist. mean %", "dist. max %", "angle mean %", "angle max %", "total")
#: Table 2's figures (%, total dimensionless) and the other names they go by (flatten's report rows)
KEYS = (("distance_mean", "dist_mean"), ("distance_max", "dist_max"), ("angle_mean",), ("angle_max",), ("total",))


def _row(r: dict[str, Any]) -> tuple[str, ...]:
    it = r.get("iteration")
    cells = []
    for names in KEYS:
        v = next((r[k] for k in names if isinstance(r.get(k), (int, float))), None)
        cells.append("—" if v is None else f"{v:.4f}")
    return ("initial" if it == 0 else str(it), *cells)


class FlattenScreen(CellScreen):
    DEFAULT_CSS = """
    FlattenScreen #table2 { height: auto; max-height: 70%; }
    FlattenScreen #stretch { height: auto; padding: 1 0; }
    FlattenScreen #flatten-side { width: 50; }
    """

    def body(self) -> ComposeResult:
        yield Static("[b]Table 2[/b] distortion during the energy minimisation", id="table2-title")
        with Horizontal():
            with Vertical():
                yield table(TABLE2_COLUMNS, id="table2", show_cursor=False)
                yield Static(id="stretch")
            with Vertical(id="flatten-side"):
                yield Picture("no pattern yet", id="distortion")
        self._shown = 0

    def on_mount(self) -> None:
        self.refresh_view()

    def _rows(self) -> list[dict[str, Any]]:
        """While a run is on, the rows its flatten reports as it goes; else the last flatten's report."""
        if self.cell.stage_run is not None:
            return self.cell.flatten_rows
        return list(stage_report(self.cell.job, "flatten").get("iterations", []))

    def on_tick(self, snap: object) -> None:
        if self.cell.stage_run is not None and len(self.cell.flatten_rows) != self._shown:
            self._fill_table()

    def _fill_table(self) -> None:
        table = self.query_one("#table2", DataTable)
        rows = list(self._rows())
        if len(rows) < self._shown or not self._shown:
            table.clear()
            self._shown = 0
        for r in rows[self._shown:]:
            table.add_row(*_row(r))
        self._shown = len(rows)
        table.scroll_end(animate=False)

    def refresh_view(self) -> None:
        self._shown = 0
        self._fill_table()
        rep = stage_report(self.cell.job, "flatten")
        st = rep.get("stretch")
        if not st:
            text = "stretch limit: not set (flatten parameter stretch_limit)" if rep else "not flattened yet"
        elif st.get("exceeded"):
            worst = "\n".join(f"  {w['strain_pct']:+.2f} % at flat ({w['at_flat_mm'][0]:.1f}, {w['at_flat_mm'][1]:.1f}) mm"
                              for w in st.get("worst", [])[:3])
            text = (f"[b red]stretch limit {st['limit_pct']:.2f} % exceeded[/] on {st['edges_over']} of "
                    f"{st['edges_total']} edges (max {st['max_strain_pct']:.2f} %):\n{worst}")
        else:
            text = f"[green]within the stretch limit {st['limit_pct']:.2f} %[/] (max {st['max_strain_pct']:.2f} %)"
        self.query_one("#stretch", Static).update(text)
        pic = self.query_one("#distortion", Picture)
        path = find_artefact(self.cell.job, "flatten", "map", "distortion")
        if path is None:
            pic.show(None, "no pattern yet")
        else:
            with Image.open(path) as im:
                im.thumbnail((96, 76))
                pic.show(im.convert("RGB"), "pattern by principal strain: blue compressed, red stretched")
