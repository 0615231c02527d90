"""Cut screen: the machine (GRBL or Modbus) and its job — state, MPos/WPos, feed/spindle, overrides,
buffer, progress with the planner ETA, the program lines around the current one, alarms in words with
the action to take. Dry run (d); a real cut (s) asks first and needs a passed dry run of the same
program. Jog only by one bounded increment per key press, inside the envelope; k cancels a jog.
"""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical

from cellctl.machine import MachineSnapshot
from cellctl.tui.dialogs import Confirm
from cellctl.tui.panels import JobPanel, LiveText, MachinePanel, ProgramWindow
from cellctl.tui.safety import JOG_STEPS, jog_delta
from cellctl.tui.screens.base import CellScreen


class CutScreen(CellScreen):
    BINDINGS = [
        Binding("d", "dry_run", "dry run"),
        Binding("s", "cut", "CUT"),
        Binding("left", "jog(-1,0,0)", "jog X-", show=False),
        Binding("right", "jog(1,0,0)", "jog X+", show=False),
        Binding("up", "jog(0,1,0)", "jog Y+", show=False),
        Binding("down", "jog(0,-1,0)", "jog Y-", show=False),
        Binding("pageup", "jog(0,0,1)", "jog Z+", show=False),
        Binding("pagedown", "jog(0,0,-1)", "jog Z-", show=False),
        Binding("j", "jog_step", "jog step"),
        Binding("k", "jog_cancel", "jog cancel"),
        Binding("plus,equals_sign", "feed(10)", "feed +10%", show=False),
        Binding("minus", "feed(-10)", "feed -10%", show=False),
        Binding("0", "feed(0)", "feed 100%", show=False),
        Binding("u", "unlock", "unlock", show=False),
        Binding("h", "home", "home"),
    ]
    DEFAULT_CSS = "CutScreen #cut-side { width: 1fr; } CutScreen #cut-main { width: 84; }"

    def __init__(self) -> None:
        super().__init__()
        self.jog_step = JOG_STEPS[1]   # mm

    def body(self) -> ComposeResult:
        with Horizontal():
            with Vertical(id="cut-main"):
                yield MachinePanel(id="machine")
                yield JobPanel(id="job")
            with Vertical(id="cut-side"):
                yield ProgramWindow(id="program")
                yield LiveText(id="jog")

    def on_mount(self) -> None:
        self._show_jog()

    def _show_jog(self) -> None:
        self.query_one("#jog", LiveText).put(
            f"jog step [b]{self.jog_step:g} mm[/b] at {self.cell.jog_feed:g} mm/min  "
            "(arrows X/Y, PgUp/PgDn Z, j step, k cancel)\n"
            f"cut gate: {self.cell.ops.gate.why_not(self.cell.ops.program_sha()) or 'dry run passed: s cuts'}")

    def on_tick(self, snap: MachineSnapshot | None) -> None:
        if snap is None:
            return
        self.query_one(MachinePanel).show(snap)
        prog = self.cell.ops.program()
        self.query_one(JobPanel).show(snap, prog.name if prog else "")
        self.query_one(ProgramWindow).show(prog, snap.line)

    def refresh_view(self) -> None:
        self._show_jog()

    # ------------------------------------------------------------ actions
    def action_dry_run(self) -> None:
        app = self.cell
        if app.controller is not None and not app.may_move():
            return
        app.start_work("dry run", lambda p, c: app.ops.dry_run(p, c), done=lambda r: r.message)

    def action_cut(self) -> None:
        app = self.cell
        if not app.may_move():
            return
        why = app.ops.gate.why_not(app.ops.program_sha())
        if why is not None:
            app.say(f"cut refused: {why}")
            return
        prog = app.ops.program()

        def answered(yes: bool | None) -> None:
            if yes and app.may_move():
                app.start_work("cut", lambda p, c: app.ops.real_cut(p, c), done=str)
            elif not yes:
                app.say("cut not started")

        app.push_screen(Confirm(f"Start the REAL cut of {prog.name if prog else '?'} on the {app.kind} machine?\n"
                                "The tool will move and cut. Space holds, ctrl+x resets.",
                                yes="cut (y)", no="cancel (n)"), answered)

    def action_jog(self, sx: int, sy: int, sz: int) -> None:
        app = self.cell
        if not app.may_move():
            return
        snap = app.controller.snapshot()  # type: ignore[union-attr]
        try:
            d = jog_delta(self.jog_step, (sx, sy, sz), snap.mpos, app.profile.envelope)
        except ValueError as err:
            app.say(str(err))
            return
        app.intent("jog", app.controller.jog(*d, app.jog_feed))  # type: ignore[union-attr]

    def action_jog_step(self) -> None:
        i = JOG_STEPS.index(self.jog_step)
        self.jog_step = JOG_STEPS[(i + 1) % len(JOG_STEPS)]
        self._show_jog()

    def action_jog_cancel(self) -> None:
        if self.cell.controller is not None:
            self.cell.intent("jog cancel", self.cell.controller.jog_cancel())
            self.cell.say("jog cancelled")

    def action_feed(self, delta: int) -> None:
        ctl = self.cell.controller
        if ctl is None:
            return
        current = ctl.snapshot().overrides[0]
        target = 100 if delta == 0 else max(10, min(200, current + delta))
        self.cell.intent("feed override", ctl.override("feed", target))
        self.cell.say(f"feed override {target} %")

    def action_unlock(self) -> None:
        self.cell.action_rearm()

    def action_home(self) -> None:
        if self.cell.may_move():
            self.cell.intent("home", self.cell.controller.home())  # type: ignore[union-attr]
            self.cell.say("homing")
