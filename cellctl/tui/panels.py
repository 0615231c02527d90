"""The terminal UI's panels: each renders one part of a :class:`MachineSnapshot`.

Pure rendering: a panel gets a snapshot through :meth:`show` and never touches a link.
Positions mm, feeds mm/min, times s.
"""

from __future__ import annotations

from textual.app import ComposeResult
from textual.containers import Vertical
from textual.widgets import ProgressBar, Static

from cellctl.machine import MachineSnapshot


def _vec(v: tuple[float, float, float] | None) -> str:
    return "—" if v is None else "  ".join(f"{a} {c:9.3f}" for a, c in zip("XYZ", v))


def _clock(seconds: float | None) -> str:
    if seconds is None:
        return "—"
    s = int(round(seconds))
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}"


class LiveText(Static):
    """A Static re-rendered only when its text changes (the screens refresh at 5 Hz; most of it stands)."""

    _text: str | None = None

    def put(self, text: str) -> None:
        if text != self._text:
            self._text = text
            self.update(text)


class MachinePanel(LiveText):
    """Controller state, link, positions, feed and overrides, last alarm."""

    DEFAULT_CSS = """
    MachinePanel { border: round $accent; padding: 0 1; height: auto; }
    """

    def show(self, snap: MachineSnapshot) -> None:
        alarm = f"ALARM:{snap.last_alarm.code} {snap.last_alarm.text}" if snap.last_alarm else "none"
        f, r, s = snap.overrides
        lines = [
            f"[b]{snap.state}[/b]   link: {snap.link}   firmware: {snap.version or '—'}",
            f"MPos  {_vec(snap.mpos)}",
            f"WPos  {_vec(snap.wpos)}",
            f"feed {snap.feed if snap.feed is not None else '—'} mm/min   "
            f"spindle {snap.spindle if snap.spindle is not None else '—'}   "
            f"overrides feed {f}% rapid {r}% spindle {s}%",
            f"planner free {snap.planner_free if snap.planner_free is not None else '—'}   "
            f"RX free {snap.rx_free if snap.rx_free is not None else '—'}   in flight {snap.window_used} B",
            f"last alarm: {alarm}",
        ]
        self.put("\n".join(lines))


class JobPanel(Vertical):
    """The job: progress bar, lines, elapsed time and ETA, errors."""

    DEFAULT_CSS = """
    JobPanel { border: round $secondary; padding: 0 1; height: auto; }
    JobPanel ProgressBar { width: 100%; }
    """

    def compose(self) -> ComposeResult:
        yield LiveText(id="job-title")
        yield ProgressBar(total=100, show_eta=False, id="job-progress")
        yield LiveText(id="job-lines")

    def show(self, snap: MachineSnapshot, program: str) -> None:
        self.query_one("#job-title", LiveText).put(f"job: [b]{program or '—'}[/b]   state: {snap.job}")
        bar = self.query_one("#job-progress", ProgressBar)
        if bar.progress != 100.0 * snap.progress:
            bar.update(progress=100.0 * snap.progress)
        errors = "; ".join(f"line {e.line}: error:{e.code} {e.text}" for e in snap.errors[-3:]) or "none"
        self.query_one("#job-lines", LiveText).put(
            f"line {snap.line}   acked {snap.lines_acked}/{snap.lines_total}   sent {snap.lines_sent}   "
            f"elapsed {_clock(snap.elapsed_s)}   ETA {_clock(snap.eta_s)}\n"
            f"errors: {errors}\n{snap.message}"
        )


class ProgramWindow(LiveText):
    """The program lines around the current one (the last acknowledged), the current marked."""

    DEFAULT_CSS = "ProgramWindow { border: round $panel; padding: 0 1; height: auto; }"

    def __init__(self, around: int = 3, *, id: str | None = None) -> None:  # noqa: A002
        super().__init__(id=id)
        self.around = around
        self._path: str | None = None
        self._lines: list[str] = []

    def show(self, path: object, line: int) -> None:
        """``path`` the program file (or None), ``line`` the 1-based source line now running."""
        if path is None:
            self.put("no program")
            return
        if str(path) != self._path:
            self._path = str(path)
            try:
                with open(self._path, encoding="utf-8", errors="replace") as fh:
                    self._lines = fh.read().splitlines()
            except OSError as err:
                self._lines = [f"cannot read: {err.strerror}"]
        cur = max(line, 1)
        lo = max(1, cur - self.around)
        hi = min(len(self._lines), lo + 2 * self.around)
        out = []
        for n in range(lo, hi + 1):
            text = self._lines[n - 1] if n - 1 < len(self._lines) else ""
            mark = "▶" if n == cur and line > 0 else " "
            out.append(f"{mark}{n:6d}  {text}" if mark == " " else f"[reverse]{mark}{n:6d}  {text}[/]")
        self.put("\n".join(out) or "empty program")
