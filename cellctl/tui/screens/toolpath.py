"""Toolpath screen: the program's moves in cut order, statistics, the estimated time."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import Static

from cellctl.errors import CellError
from cellctl.tui.operations import find_artefact
from cellctl.tui.pictures import Picture
from cellctl.tui.render import line_drawing, profile_blocks, toolpath_picture, toolpath_stats
from cellctl.tui.screens.base import CellScreen
from cellctl.tui.screens.reports import stage_figures


class ToolpathScreen(CellScreen):
    DEFAULT_CSS = "ToolpathScreen #toolpath-stats { width: 44; padding: 1; }"

    def body(self) -> ComposeResult:
        with Horizontal():
            yield Picture("no toolpath yet", id="toolpath")
            with Vertical(id="toolpath-stats"):
                yield Static(id="stats")
        self._key: tuple[str, float] | None = None

    def on_mount(self) -> None:
        self.refresh_view()

    def refresh_view(self) -> None:
        prog = self.cell.ops.program()
        pic = self.query_one("#toolpath", Picture)
        stats = self.query_one("#stats", Static)
        if prog is None or not prog.is_file():
            pic.show(None, "no toolpath yet (run the cam stage)")
            stats.update("")
            return
        key = (str(prog), prog.stat().st_mtime)
        if key == self._key:
            return
        self._key = key
        text = prog.read_text(encoding="utf-8", errors="replace")
        try:
            blocks = profile_blocks(text, self.cell.profile)
        except CellError as err:
            pic.show(None, f"{prog.name}: {err}")
            return
        from cellctl.cam.estimate import estimate_seconds

        st = toolpath_stats(blocks, estimate_seconds(text, self.cell.profile))
        cam_picture = find_artefact(self.cell.job, "cam", "picture") if self.cell.ops.job_mode() else None
        if cam_picture is not None:   # CAM's own preview: cuts, leads, tabs, travels, the order numbered
            pic.show(line_drawing(cam_picture, (120, 80)), f"{prog.name}: cuts blue, leads green, tabs orange, "
                                                            "travels red; numbers = cut order")
        else:
            pic.show(toolpath_picture(blocks, (120, 80)),
                     f"{prog.name}: cuts coloured by order (blue first, orange last), rapids red")
        figs = stage_figures(self.cell.job, "cam")
        extra = [f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in figs.items()
                 if not isinstance(v, (list, dict))]
        stats.update("\n".join(["[b]statistics[/b]", *st.lines(), "", *extra]))
