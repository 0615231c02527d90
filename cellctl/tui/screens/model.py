"""Model screen: Table 1 (the seed paper's accuracy table), a residual histogram, the points seen from above."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import DataTable, Static

from cellctl.tui.operations import find_artefact
from cellctl.tui.pictures import Histogram, Picture
from cellctl.tui.render import line_drawing, points_picture
from cellctl.tui.screens.base import CellScreen, table
from cellctl.tui.screens.reports import stage_figures, stage_report

TABLE1_COLUMNS = ("", "X (mm)", "Y (mm)", "Z (mm)", "RMS residual (px)", "Residual max (px)")


class ModelScreen(CellScreen):
    DEFAULT_CSS = """
    ModelScreen #table1 { height: 5; }
    ModelScreen #model-side { width: 52; }
    """

    def body(self) -> ComposeResult:
        yield Static("[b]Table 1[/b] 3D model accuracy: vertex position error (95 % confidence), "
                     "RMS and maximum image residual", id="table1-title")
        yield table(TABLE1_COLUMNS, id="table1", show_cursor=False)
        with Horizontal():
            with Vertical():
                yield Histogram(id="residuals")
                yield Static(id="model-figures")
            with Vertical(id="model-side"):
                yield Picture("no points yet", id="points")

    def on_mount(self) -> None:
        self.refresh_view()

    def refresh_view(self) -> None:
        job = self.cell.job
        rep = stage_report(job, "reconstruct")
        table = self.query_one("#table1", DataTable)
        table.clear()
        t1 = rep.get("table1") or {}
        for row in ("Average", "Maximum"):
            vals = t1.get(row)
            table.add_row(row, *(f"{v:.3f}" if isinstance(v, (int, float)) else "—" for v in (vals or [None] * 5)))
        self._show_residuals(rep)
        figs = {**stage_figures(job, "reconstruct"), **stage_figures(job, "model")}
        self.query_one("#model-figures", Static).update(
            "  ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                      for k, v in figs.items() if not isinstance(v, (list, dict))) or "not reconstructed yet")
        self._show_points()

    def _show_residuals(self, rep: dict) -> None:
        """Every dot observation's image residual |r| (report.json's ``residuals``); a report written
        before those were kept: the RMS residual of each view."""
        hist = self.query_one("#residuals", Histogram)
        dots = (rep.get("residuals") or {}).get("dots")
        if dots is not None:
            hist.show(dots, f"image residual |r| of each dot observation ({len(dots)})", "px")
            return
        views = [v for v in rep.get("per_view", []) if v.get("rms_px") is not None]
        hist.show([v["rms_px"] for v in views], f"RMS residual per view ({len(views)} views)", "px")

    def _show_points(self) -> None:
        pic = self.query_one("#points", Picture)
        mesh = find_artefact(self.cell.job, "model", "picture")
        if mesh is not None:
            pic.show(line_drawing(mesh, (100, 72)), "measured points (red) and the mesh (grey), oblique view")
            return
        path = find_artefact(self.cell.job, "reconstruct", "points")
        if path is None:
            pic.show(None, "no points yet")
            return
        from cellctl.photogrammetry.report import read_ply_points

        try:
            xyz, _ = read_ply_points(path)
        except (OSError, ValueError, KeyError) as err:
            pic.show(None, f"{path.name}: unreadable ({err})")
            return
        pic.show(points_picture(xyz, (100, 72)), f"{len(xyz)} points, top view, colour = height")
