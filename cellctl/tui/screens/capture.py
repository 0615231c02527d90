"""Capture screen: the frames with thumbnails (a strip around the selected one, and the selected one
larger), detections per frame, the calibration and per-view error; grab more frames from a live camera."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.widgets import DataTable, Static

from cellctl.tui.forms import grab_form
from cellctl.tui.pictures import Picture
from cellctl.tui.render import thumbnail
from cellctl.tui.screens.base import CellScreen, table


def _n(v: object, fmt: str = "{}") -> str:
    return "—" if v is None else fmt.format(v)


class CaptureScreen(CellScreen):
    BINDINGS = [
        Binding("t", "toggle_frame", "exclude/include"),
        Binding("n", "rerun", "rerun calibrate+"),
        Binding("g", "grab", "grab frames"),
    ]
    DEFAULT_CSS = """
    CaptureScreen #frames { height: 1fr; }
    CaptureScreen #strip { height: auto; }
    CaptureScreen #strip Picture { width: 1fr; }
    CaptureScreen #capture-side { width: 52; }
    """
    STRIP = 5   # thumbnails in the strip

    def body(self) -> ComposeResult:
        self._thumbs: dict[tuple[str, float, tuple[int, int]], Any] = {}
        with Horizontal():
            with Vertical():
                yield table(("frame", "use", "targets", "dots", "view err px"), id="frames", cursor_type="row",
                            zebra_stripes=True)
                with Horizontal(id="strip"):
                    for i in range(self.STRIP):
                        yield Picture("", rows=5, id=f"strip-{i}")
            with Vertical(id="capture-side"):
                yield Static(id="calibration")
                yield Picture("no frame", rows=12, id="thumb")

    def on_mount(self) -> None:
        self.refresh_view()

    def refresh_view(self) -> None:
        job = self.cell.job
        table = self.query_one("#frames", DataTable)
        row = table.cursor_row
        table.clear()
        if job is None:
            self.query_one("#calibration", Static).update("no job open")
            return
        for f in job.frames():
            table.add_row(f.name, "[red]excluded[/]" if f.excluded else "yes", _n(f.targets), _n(f.dots),
                          _n(f.view_error_px, "{:.3f}"), key=f.name)
        if table.row_count:
            table.move_cursor(row=min(max(row, 0), table.row_count - 1))
        cal = {s.name: s for s in job.status()}.get("calibrate")
        lines = ["[b]calibration[/b]"]
        if cal is None or not cal.figures:
            lines.append(f"not calibrated yet ({cal.state if cal else '—'})")
        else:
            for k, v in cal.figures.items():
                if not isinstance(v, (list, dict)):
                    lines.append(f"{k:18} {v:.4g}" if isinstance(v, float) else f"{k:18} {v}")
        self.query_one("#calibration", Static).update("\n".join(lines))
        self._show_thumb()

    def _frame(self):  # type: ignore[no-untyped-def]
        job = self.cell.job
        table = self.query_one("#frames", DataTable)
        frames = job.frames() if job is not None else []
        return frames[table.cursor_row] if 0 <= table.cursor_row < len(frames) else None

    def _thumb(self, path: Path, size: tuple[int, int]) -> Any:
        """The frame scaled to ``size`` px, decoded once per file version."""
        key = (str(path), path.stat().st_mtime, size)
        if key not in self._thumbs:
            self._thumbs[key] = thumbnail(path, size)
        return self._thumbs[key]

    def _show_thumb(self) -> None:
        f = self._frame()
        pic = self.query_one("#thumb", Picture)
        if f is None or not f.path.is_file():
            pic.show(None, "no frame")
        else:
            pic.show(self._thumb(f.path, (96, 64)), f"{f.name}{'  (excluded)' if f.excluded else ''}")
        frames = self.cell.job.frames() if self.cell.job is not None else []
        cur = self.query_one("#frames", DataTable).cursor_row
        first = max(0, min(cur - self.STRIP // 2, len(frames) - self.STRIP))
        for i in range(self.STRIP):
            k = first + i
            strip = self.query_one(f"#strip-{i}", Picture)
            if k < len(frames) and frames[k].path.is_file():
                mark = "▶" if k == cur else " "
                strip.show(self._thumb(frames[k].path, (30, 20)),
                           f"{mark}{frames[k].path.stem}{' ✗' if frames[k].excluded else ''}")
            else:
                strip.show(None, "")

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        self._show_thumb()

    def action_toggle_frame(self) -> None:
        f = self._frame()
        if f is None or self.cell.job is None:
            return
        self.cell.job.exclude_frame(f.name, not f.excluded)
        self.cell.say(f"{f.name} {'excluded' if not f.excluded else 'included'}: calibrate and reconstruct are stale")
        self.refresh_view()

    def action_rerun(self) -> None:
        ops = self.cell.ops
        self.cell.start_work("run calibrate", lambda p, c: ops.job.run(  # type: ignore[union-attr]
            from_="calibrate", until="reconstruct", force=("calibrate",), progress=p, cancel=c),
            done=lambda states: "calibrate and reconstruct rerun")

    grab_source = "0"   # the camera of the last grab (the form offers it again)

    def action_grab(self) -> None:
        """Ask camera, count and interval; grab in a worker (progress, c cancels); the list refreshes after."""
        job = self.cell.job
        if job is None:
            self.cell.say("no job open: make one first")
            return

        def grab(values: dict[str, str] | None) -> None:
            if values is None:
                return
            src, n, dt = values["source"], int(values["count"]), float(values["interval"])
            self.grab_source = src
            self.cell.start_work(f"grab from {src}", lambda p, c: job.add_frames(src, n, dt, progress=p, cancel=c),
                                 done=lambda names: f"grabbed {len(names)} frames from {src} "
                                                    f"({names[0]} … {names[-1]}): import and after are stale")

        self.app.push_screen(grab_form(self.grab_source), grab)
