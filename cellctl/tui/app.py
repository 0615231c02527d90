"""The operator's terminal UI over the cell job and one machine.

The app holds a :class:`~cellctl.machine.MachineController` (never a driver) and a cell job (the
``cellctl.cell`` API) or a lone program. Six screens — Job, Capture, Model, Flatten, Toolpath, Cut —
are reached by the keys 1-6 shown in the footer. Long work (stages, dry runs, cuts) runs in Textual
worker threads with a progress bar and can be cancelled (``c``). Safety on every screen: ``space``
feed hold and ``ctrl+x`` soft reset are priority bindings that work whatever has focus; after an
alarm or a lost link nothing moves until the operator re-arms (``a``); quitting during a job holds
the machine first, then asks. The screens render the controller's snapshot at ``refresh_hz``.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import threading
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from textual import work
from textual.app import App
from textual.binding import Binding

from cellctl.errors import CellError
from cellctl.machine import JOB_HOLD, JOB_RUNNING, MachineController, MachineSnapshot
from cellctl.profile import MachineProfile, load_profile
from cellctl.tui.dialogs import Confirm
from cellctl.tui.operations import JobLike, Operations
from cellctl.tui.safety import Interlock
from cellctl.tui.screens import SCREENS
from cellctl.tui.screens.base import CellScreen

log = logging.getLogger("cellctl.tui")

#: how far below the UI a worker's thread (and the stage processes it starts) runs on the CPU
WORK_NICE = 10


def lower_priority(step: int = WORK_NICE) -> None:
    """Lower the calling thread's CPU priority by ``step`` (Linux: the nice value is per thread, and
    processes it starts inherit it), so the keys and the machine screen win the CPU over a bundle
    adjustment or a flattening. Elsewhere nice is per process, so nothing is done."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError):
            os.nice(step)


@dataclass
class StageRun:
    """The work a worker is doing now (read by the screens' progress bars)."""

    label: str
    fraction: float | None = None
    message: str = "starting"
    cancel: threading.Event = field(default_factory=threading.Event)


class CellApp(App[int]):
    """Terminal UI over a cell job and/or a machine controller."""

    TITLE = "cellctl"
    BINDINGS = [
        Binding("space", "hold", "feed hold", priority=True),
        Binding("ctrl+x", "reset", "soft reset", priority=True),
        Binding("x", "stop", "stop"),
        Binding("r", "resume", "resume"),
        Binding("a", "rearm", "re-arm"),
        Binding("c", "cancel_work", "cancel"),
        *[Binding(key, f"show('{name}')", name.capitalize()) for name, (key, _) in SCREENS.items()],
        Binding("q", "quit", "quit"),
    ]

    def __init__(self, controller: MachineController | None = None, *, job: JobLike | None = None,
                 program: Path | None = None, profile: MachineProfile | None = None, kind: str = "GRBL",
                 jog_feed: float = 500.0,
                 refresh_hz: float = 5.0, first_screen: str | None = None, connect: bool = True,
                 on_connected: Callable[[MachineController], None] | None = None,
                 new_job: str | None = None) -> None:
        super().__init__()
        self.controller = controller
        self.job = job
        self.profile = profile or load_profile()
        self.ops = Operations(controller, job, program, self.profile)
        self.kind = kind
        self.jog_feed = jog_feed   # mm/min
        self.refresh_hz = refresh_hz
        self.interlock = Interlock()
        self.stage_run: StageRun | None = None
        self.flatten_rows: list[dict[str, Any]] = []   # live Table 2 rows of the running flatten
        self.message = ""
        self.history: list[str] = []
        self.connected = False
        self.last_snapshot: MachineSnapshot | None = None
        self._connect = connect and controller is not None
        self._on_connected = on_connected
        self._new_job = new_job   # not None: offer the new-job form at start, this folder filled in
        self._first = first_screen or ("job" if job is not None or new_job is not None else "cut")

    # ------------------------------------------------------------ lifecycle
    def on_mount(self) -> None:
        for name, (_, cls) in SCREENS.items():
            self.install_screen(cls(), name=name)
        self.push_screen(self._first)
        if self._new_job is not None:
            self.offer_new_job(self._new_job)
        if self._connect:
            self.say(f"connecting to {getattr(self.controller.backend, 'url', 'the machine')} …")  # type: ignore[union-attr]
            self.connect()
        self.set_interval(1.0 / self.refresh_hz, self.tick)

    @work(thread=True, exclusive=True, group="link")
    def connect(self) -> None:
        assert self.controller is not None
        try:
            self.controller.open()
            if self._on_connected is not None:
                self._on_connected(self.controller)
        except CellError as err:
            self.call_from_thread(self.say, f"cannot connect: {err}")
            return
        self.connected = True
        self.call_from_thread(self.say, "connected")

    def fresh_snapshot(self) -> MachineSnapshot | None:
        """The controller's snapshot now (fed to the interlock), or None without a machine."""
        snap = self.controller.snapshot() if self.controller is not None else None
        if snap is not None:
            self.interlock.observe(snap)
        self.last_snapshot = snap
        return snap

    def tick(self) -> None:
        snap = self.fresh_snapshot()
        screen = self._cell_screen()
        if screen is not None:
            screen.tick(snap)

    def _cell_screen(self) -> CellScreen | None:
        """The screen shown, when it is one of the cell's (not a dialog; none while closing)."""
        screen = self.screen_stack[-1] if self.screen_stack else None
        return screen if isinstance(screen, CellScreen) else None

    def say(self, text: str) -> None:
        """The latest event in words, shown on every screen's status line."""
        self.message = text
        self.history.append(text)
        screen = self._cell_screen()
        if screen is not None:
            screen.tick(self.last_snapshot)

    def refresh_screens(self) -> None:
        for name in SCREENS:
            scr = self.get_screen(name)
            if isinstance(scr, CellScreen) and scr.is_mounted and scr.composed():
                scr.refresh_view()

    # ---------------------------------------------------------- navigation
    def action_show(self, name: str) -> None:
        current = self._cell_screen()
        if current is not None and current is not self.get_screen(name):
            self.switch_screen(name)

    # ------------------------------------------------------------- workers
    def start_work(self, label: str, fn: Callable[[Callable[[Any], None], threading.Event], Any],
                   done: Callable[[Any], str] | None = None) -> bool:
        """Run ``fn(progress, cancel)`` on a worker thread; one piece of work at a time."""
        if self.stage_run is not None:
            self.say(f"busy: {self.stage_run.label} is running (c cancels it)")
            return False
        run = self.stage_run = StageRun(label)
        self.flatten_rows = []
        self._work(run, fn, done)
        return True

    @work(thread=True, group="stage")
    def _work(self, run: StageRun, fn: Callable[..., Any], done: Callable[[Any], str] | None) -> None:
        lower_priority()   # this thread only; the controller thread streams at the normal priority
        def progress(ev: Any) -> None:   # on the worker thread: plain attribute writes, rendered at tick
            run.fraction = getattr(ev, "fraction", None)
            run.message = f"{getattr(ev, 'stage', '')} {getattr(ev, 'message', '')}".strip()
            data = getattr(ev, "data", None) or {}
            if getattr(ev, "stage", "") == "flatten" and "iteration" in data:
                self.flatten_rows.append(dict(data))

        try:
            result = fn(progress, run.cancel)
            text = done(result) if done else f"{run.label}: done"
        except CellError as err:
            text = f"{run.label}: {err}"
        except Exception as err:  # a bug in a stage must not take the operator's screen (and keys) away
            log.exception("%s failed", run.label)
            text = f"{run.label}: internal error: {type(err).__name__}: {err}"
        self.call_from_thread(self._work_finished, text)

    def _work_finished(self, text: str) -> None:
        self.stage_run = None
        self.say(text)
        self.refresh_screens()

    def action_cancel_work(self) -> None:
        if self.stage_run is None:
            self.say("nothing to cancel")
            return
        self.stage_run.cancel.set()
        self.say(f"cancelling {self.stage_run.label} …")

    # ------------------------------------------------------------- a new job
    def offer_new_job(self, folder: str = "") -> None:
        """The new-job form (folder, source, machine profile); on submit create_job runs in a worker
        and the Job screen opens the new job."""
        from cellctl.tui.forms import new_job_form

        if self.stage_run is not None:
            self.say(f"busy: {self.stage_run.label} is running (c cancels it)")
            return

        def answered(values: dict[str, str] | None) -> None:
            if values is None:
                self.say("no new job" + ("" if self.job is not None else ": o on the Job screen makes one"))
            else:
                self.start_work(f"new job {values['folder']}", lambda p, c: make_job(values, p, c),
                                done=self._job_made)

        machine = self.profile.source if Path(self.profile.source).is_file() else ""
        self.push_screen(new_job_form(folder, machine), answered)

    def _job_made(self, job: Any) -> str:   # on the worker thread
        self.call_from_thread(self.set_job, job)
        return f"job {job.root} made from {job.doc()['source']['kind']} ({len(job.frames())} frames): n runs the import"

    def set_job(self, job: JobLike) -> None:
        """Open ``job`` in place of the one open (the screens re-read it)."""
        self.job = self.ops.job = job
        self.refresh_screens()
        self.action_show("job")

    # ------------------------------------------------------------- intents
    def intent(self, name: str, future: Future[Any]) -> None:
        def done(f: Future[Any]) -> None:   # on the controller's thread
            err = f.exception()
            if err is not None and self.is_running:
                with contextlib.suppress(RuntimeError):   # the app closed meanwhile
                    self.call_from_thread(self.say, f"{name}: {err}")

        future.add_done_callback(done)

    def may_move(self) -> bool:
        """True when a motion intent may go out; else say why not."""
        if self.controller is None or not self.connected:
            self.say("not connected to a machine")
            return False
        why = self.interlock.why_locked(self.controller.snapshot())
        if why is not None:
            self.say(why)
            return False
        return True

    def action_hold(self) -> None:
        if self.controller is not None:
            self.intent("hold", self.controller.hold())
            self.say("feed hold")

    def action_reset(self) -> None:
        if self.controller is not None:
            self.intent("reset", self.controller.reset())
            self.say("soft reset")

    def action_stop(self) -> None:
        if self.controller is not None:
            self.intent("stop", self.controller.stop())
            self.say("stop: job ended, buffers flushed")

    def action_resume(self) -> None:
        if self.may_move():
            self.intent("resume", self.controller.resume())  # type: ignore[union-attr]

    def action_rearm(self) -> None:
        """After an alarm: unlock; after a lost link: reconnect. Then motion is allowed again."""
        if self.controller is None:
            return
        snap = self.controller.snapshot()
        if snap.link == "link lost":
            self.intent("re-arm", self.controller.rearm())
        elif snap.state.startswith("Alarm") or self.interlock.locked:
            self.intent("unlock", self.controller.unlock())
        self.interlock.rearm()
        self.say("re-armed: motion allowed")

    async def action_quit(self) -> None:
        snap = self.controller.snapshot() if self.controller is not None else None
        busy = snap is not None and snap.job in (JOB_RUNNING, JOB_HOLD)
        if not busy and self.stage_run is None:
            self._leave()
            return
        if busy:
            self.action_hold()   # hold first, ask afterwards
        what = "a job is on the machine (held now)" if busy else f"{self.stage_run.label} is running"  # type: ignore[union-attr]
        self.push_screen(Confirm(f"Quit? {what}.\nQuitting stops it.", yes="quit (y)", no="stay (n)"),
                         self._quit_answer)

    def _quit_answer(self, yes: bool | None) -> None:
        if not yes:
            self.say("staying; the machine is held: r resumes, x stops")
            return
        if self.stage_run is not None:
            self.stage_run.cancel.set()
        if self.controller is not None:
            try:
                self.controller.stop().result(5)
            except Exception:  # noqa: BLE001 - leaving anyway; the controller closes below
                pass
        self._leave()

    def _leave(self) -> None:
        if self.controller is not None:
            self.controller.close()
        self.exit(0)


def make_job(values: dict[str, str], progress: Callable[[Any], None], cancel: threading.Event) -> Any:
    """create_job from the new-job form's values (checked by the form). A camera grabs at the
    interval and stops at the next frame on cancel (the job keeps the frames grabbed)."""
    from cellctl.cell import ProgressEvent, create_job
    from cellctl.cell.grabbing import interval_trigger

    kind, src, n = values["kind"], values["source"], int(values["count"])
    machine = Path(values["machine"]).expanduser() if values.get("machine") else None
    progress(ProgressEvent("new job", None, f"{kind} {src} …"))
    if kind == "frames":
        kw: dict[str, Any] = {"frames": Path(src).expanduser()}
    elif kind == "sim":
        kw = {"sim": src, "grab": n, "sim_options": {"calib_views": max(5, min(12, n))}}
    else:
        trigger = interval_trigger(float(values["interval"]), cancel)

        def wait_key(k: int) -> bool:
            progress(ProgressEvent("new job", k / n, f"grab {k + 1}/{n} from {src}"))
            return trigger(k)

        kw = {"camera": src, "grab": n, "wait_key": wait_key}
    return create_job(Path(values["folder"]).expanduser(), machine=machine, **kw)
