"""The cell's terminal UI: one screen to watch and drive the machine and its job.

The app holds a :class:`~cellctl.machine.MachineController` (never a driver). Keys become
intents (start, hold, resume, stop, jog, overrides, unlock, home, re-arm); the screen renders
the controller's snapshot at 5 Hz, so a slow terminal never slows the stream. Connecting runs
in a Textual worker thread. Jogging is incremental (one key press = one step of
``jog_step`` mm), so nothing keeps moving when a key is released.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from textual import work
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.widgets import Footer, Header, RichLog

from cellctl.errors import CellError
from cellctl.machine import Job, MachineController, MachineSnapshot
from cellctl.tui.panels import JobPanel, MachinePanel

JOG_STEPS = (0.1, 1.0, 10.0)  # mm


class CellApp(App[int]):
    """Terminal UI over one machine controller and (optionally) one program."""

    TITLE = "cellctl"
    CSS = "RichLog { height: 1fr; border: round $panel; }"
    BINDINGS = [
        Binding("s", "start", "start job"),
        Binding("space", "hold", "feed hold"),
        Binding("r", "resume", "resume"),
        Binding("x", "stop", "stop"),
        Binding("ctrl+x", "reset", "soft reset", show=False),
        Binding("u", "unlock", "unlock"),
        Binding("h", "home", "home"),
        Binding("a", "rearm", "re-arm"),
        Binding("left", "jog(-1,0,0)", "jog X-", show=False),
        Binding("right", "jog(1,0,0)", "jog X+", show=False),
        Binding("up", "jog(0,1,0)", "jog Y+", show=False),
        Binding("down", "jog(0,-1,0)", "jog Y-", show=False),
        Binding("pageup", "jog(0,0,1)", "jog Z+", show=False),
        Binding("pagedown", "jog(0,0,-1)", "jog Z-", show=False),
        Binding("j", "jog_step", "jog step"),
        Binding("plus,equals_sign", "feed(10)", "feed +10%", show=False),
        Binding("minus", "feed(-10)", "feed -10%", show=False),
        Binding("0", "feed(0)", "feed 100%", show=False),
        Binding("q", "quit", "quit"),
    ]

    def __init__(self, controller: MachineController, program: Path | None = None,
                 make_job: Callable[[Path], Job] | None = None, jog_feed: float = 500.0,
                 refresh_hz: float = 5.0) -> None:
        super().__init__()
        self.controller = controller
        self.program = program
        self.make_job = make_job
        self.jog_feed = jog_feed  # mm/min
        self.jog_step = JOG_STEPS[1]  # mm
        self.refresh_hz = refresh_hz
        self.connected = False
        self._last_message = ""

    def compose(self) -> ComposeResult:
        yield Header()
        yield MachinePanel(id="machine")
        yield JobPanel(id="job")
        yield RichLog(id="log", markup=False, wrap=True)
        yield Footer()

    def on_mount(self) -> None:
        self.say(f"connecting to {getattr(self.controller.backend, 'url', 'the machine')} …")
        self.connect()
        self.set_interval(1.0 / self.refresh_hz, self.refresh_view)

    # ------------------------------------------------------------- workers
    @work(thread=True, exclusive=True, group="link")
    def connect(self) -> None:
        try:
            self.controller.open()
        except CellError as err:
            self.call_from_thread(self.say, f"cannot connect: {err}")
            return
        self.connected = True
        self.call_from_thread(self.say, "connected")

    # ------------------------------------------------------------ rendering
    def refresh_view(self) -> None:
        snap: MachineSnapshot = self.controller.snapshot()
        self.query_one(MachinePanel).show(snap)
        self.query_one(JobPanel).show(snap, self.program.name if self.program else "")
        if snap.message and snap.message != self._last_message:
            self._last_message = snap.message
            self.say(snap.message)

    def say(self, text: str) -> None:
        self.query_one(RichLog).write(text)

    # ------------------------------------------------------------- intents
    def _intent(self, name: str, future) -> None:  # type: ignore[no-untyped-def]
        def done(f) -> None:  # type: ignore[no-untyped-def]
            err = f.exception()
            if err is not None:
                self.call_from_thread(self.say, f"{name}: {err}")

        future.add_done_callback(done)

    def _check_connected(self) -> bool:
        if not self.connected:
            self.say("not connected")
        return self.connected

    def action_start(self) -> None:
        if not self._check_connected():
            return
        if self.program is None or self.make_job is None:
            self.say("no program loaded (start cellctl tui with a G-code file)")
            return
        self.say(f"pre-flight {self.program.name} …")
        self.start_job(self.program, self.make_job)

    @work(thread=True, exclusive=True, group="job")
    def start_job(self, program: Path, make_job: Callable[[Path], Job]) -> None:
        """Pre-flight and start on a worker thread (it waits for the controller's answers)."""
        try:
            job = make_job(program)
        except CellError as err:
            self.call_from_thread(self.say, f"refused: {err}")
            return
        if job.estimate_s is not None:
            self.call_from_thread(self.say, f"pre-flight ok; estimated run time {job.estimate_s:.1f} s")
        self._intent("start", self.controller.start(job))

    def action_hold(self) -> None:
        self._intent("hold", self.controller.hold())

    def action_resume(self) -> None:
        self._intent("resume", self.controller.resume())

    def action_stop(self) -> None:
        self._intent("stop", self.controller.stop())

    def action_reset(self) -> None:
        self._intent("reset", self.controller.reset())

    def action_unlock(self) -> None:
        self._intent("unlock", self.controller.unlock())

    def action_home(self) -> None:
        self._intent("home", self.controller.home())

    def action_rearm(self) -> None:
        self._intent("re-arm", self.controller.rearm())

    def action_jog(self, sx: int, sy: int, sz: int) -> None:
        if self._check_connected():
            s = self.jog_step
            self._intent("jog", self.controller.jog(sx * s, sy * s, sz * s, self.jog_feed))

    def action_jog_step(self) -> None:
        i = JOG_STEPS.index(self.jog_step)
        self.jog_step = JOG_STEPS[(i + 1) % len(JOG_STEPS)]
        self.say(f"jog step {self.jog_step:g} mm")

    def action_feed(self, delta: int) -> None:
        current = self.controller.snapshot().overrides[0]
        target = 100 if delta == 0 else max(10, min(200, current + delta))
        self._intent("feed override", self.controller.override("feed", target))

    async def action_quit(self) -> None:
        snap = self.controller.snapshot()
        if snap.job == "running":
            self.say("a job is running: hold (space) or stop (x) it before quitting")
            return
        self.controller.close()
        self.exit(0)
