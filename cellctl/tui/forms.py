"""Forms that gather the values of one piece of work: grab frames from a camera, make a new job.

Each field is checked as it is typed (and again on submit) by a plain function ``check(text,
values) -> reason | None`` that may look at the other fields; a refused value stays at its field
with the reason. The form is dismissed with the values (text, by field name) only when every field
passes; escape dismisses it with None.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Button, Input, Label, Static

Check = Callable[[str, dict[str, str]], str | None]
SOURCE_KINDS = ("frames", "sim", "camera")


@dataclass(frozen=True)
class Field:
    name: str
    label: str
    default: str
    check: Check
    help: str = ""


class FieldForm(ModalScreen[dict[str, str] | None]):
    """A titled form of :class:`Field`s; ctrl+s or the button submits, escape closes."""

    DEFAULT_CSS = """
    FieldForm { align: center middle; }
    FieldForm > Vertical { width: 96; height: auto; max-height: 90%; border: thick $accent; padding: 0 1;
                           background: $surface; }
    FieldForm VerticalScroll { height: auto; }
    FieldForm .form-row { height: auto; }
    FieldForm .form-name { width: 24; padding-top: 1; }
    FieldForm Input { width: 1fr; }
    FieldForm .form-reason { color: $error; padding-left: 24; height: auto; }
    FieldForm .form-reason.-empty { display: none; }
    FieldForm .form-help { color: $text-muted; padding-left: 24; height: auto; }
    FieldForm Button { margin-top: 1; }
    """
    BINDINGS = [Binding("escape", "close", "close"), Binding("ctrl+s", "submit", "submit")]

    def __init__(self, title: str, fields: list[Field], submit: str) -> None:
        super().__init__()
        self.title_text, self.fields, self.submit_label = title, {f.name: f for f in fields}, submit

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Label(f"{self.title_text} — enter checks a field, ctrl+s {self.submit_label}, escape closes")
            with VerticalScroll():
                for f in self.fields.values():
                    with Horizontal(classes="form-row"):
                        yield Label(f.label, classes="form-name")
                        yield Input(f.default, id=f"field-{f.name}")
                    yield Static("", classes="form-reason -empty", id=f"reason-{f.name}")
                    if f.help:
                        yield Static(f.help, classes="form-help")
            yield Button(f"{self.submit_label} (ctrl+s)", variant="primary", id="submit")

    def values(self) -> dict[str, str]:
        return {name: self.query_one(f"#field-{name}", Input).value.strip() for name in self.fields}

    def reason(self, name: str) -> str | None:
        """The field's reason for refusing its value now (None: accepted), shown at the field."""
        values = self.values()
        why = self.fields[name].check(values[name], values)
        shown = self.query_one(f"#reason-{name}", Static)
        shown.update(why or "")
        shown.set_class(why is None, "-empty")
        self._refused.discard(name) if why is None else self._refused.add(name)
        return why

    _refused: set[str]

    def on_mount(self) -> None:
        self._refused = set()

    def on_input_changed(self, event: Input.Changed) -> None:
        name = (event.input.id or "")[len("field-"):]
        if name not in self.fields or not hasattr(self, "_refused"):
            return
        if event.value.strip() != self.fields[name].default or name in self._refused:
            self.reason(name)
        for other in sorted(self._refused - {name}):   # a field may depend on another (the source on its kind)
            self.reason(other)

    def on_input_submitted(self, event: Input.Submitted) -> None:
        name = (event.input.id or "")[len("field-"):]
        if self.reason(name) is None:
            self.focus_next()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.action_submit()

    def action_submit(self) -> None:
        bad = [name for name in self.fields if self.reason(name) is not None]
        if bad:
            self.query_one(f"#field-{bad[0]}", Input).focus()
            return
        self.dismiss(self.values())

    def action_close(self) -> None:
        self.dismiss(None)


# ------------------------------------------------------------------ checks

def check_int(lo: int, hi: int, what: str) -> Check:
    def check(text: str, _: dict[str, str]) -> str | None:
        try:
            v = int(text)
        except ValueError:
            return f"{text!r} is not a whole number of {what}"
        return None if lo <= v <= hi else f"{v} {what}: give {lo} to {hi}"
    return check


def check_seconds(text: str, _: dict[str, str]) -> str | None:
    try:
        v = float(text)
    except ValueError:
        return f"{text!r} is not a number of seconds"
    return None if 0 <= v <= 3600 else f"{v:g} s: give 0 to 3600 s"


def check_camera(text: str, _: dict[str, str] | None = None) -> str | None:
    """A device index, a URL (scheme://…) or a path that exists (a device node or a video file)."""
    if not text:
        return "give a device index (0), a device path (/dev/video0) or a URL"
    if text.isdigit() or "://" in text:
        return None
    return None if Path(text).exists() else f"{text}: no such device or file"


def check_new_folder(text: str, _: dict[str, str]) -> str | None:
    if not text:
        return "give the folder of the new job"
    p = Path(text).expanduser()
    if (p / "job.toml").exists():
        return f"{p}: already a job folder (open it with cellctl tui {p})"
    if p.exists() and not p.is_dir():
        return f"{p}: is a file"
    if p.is_dir() and any(p.iterdir()):
        return f"{p}: folder exists and is not empty"
    parent = next((q for q in [p, *p.parents] if q.exists()), None)
    if parent is None or not parent.is_dir() or not os.access(parent, os.W_OK):
        return f"{parent}: cannot make a folder here (not writable)"
    return None


def check_kind(text: str, _: dict[str, str]) -> str | None:
    return None if text in SOURCE_KINDS else f"choose one of {', '.join(SOURCE_KINDS)}"


def check_source(text: str, values: dict[str, str]) -> str | None:
    """What ``source`` names for the chosen kind: a folder of frames, a scene, a camera."""
    kind = values.get("kind", "")
    if kind == "frames":
        from drivers.camera import IMAGE_EXTENSIONS

        p = Path(text).expanduser()
        if not text or not p.is_dir():
            return f"{text or '(empty)'}: no such folder of frames"
        n = sum(1 for q in p.iterdir() if q.is_file() and q.suffix.lower() in IMAGE_EXTENSIONS)
        return None if n else f"{p}: no image frames (JPEG, PNG or TIFF) in it"
    if kind == "sim":
        from simulators.camera.scenes import SCENES

        return None if text in SCENES else f"{text or '(empty)'}: no such scene (scenes: {', '.join(sorted(SCENES))})"
    if kind == "camera":
        return check_camera(text)
    return "choose the kind of source first"


def check_profile(text: str, _: dict[str, str]) -> str | None:
    if not text:
        return None   # the default profile
    from cellctl.errors import CellError
    from cellctl.profile import load_profile

    try:
        load_profile(Path(text).expanduser())
    except CellError as err:
        return str(err)
    return None


# ------------------------------------------------------------------ the two forms

def grab_form(source: str = "0") -> FieldForm:
    return FieldForm("[b]grab frames[/b] from a live camera", [
        Field("source", "camera", source, check_camera, "device index, device path or URL (a video file plays as one)"),
        Field("count", "frames", "8", check_int(1, 500, "frames")),
        Field("interval", "interval (s)", "1.0", check_seconds, "seconds between grabs (0: as fast as it delivers)"),
    ], "grab")


def new_job_form(folder: str = "", machine: str = "") -> FieldForm:
    return FieldForm("[b]new job[/b]", [
        Field("folder", "job folder", folder, check_new_folder, "a new or empty folder"),
        Field("kind", "source", "frames", check_kind, "frames (a folder of photos), sim (a simulated scene) "
                                                      "or camera (grab from a live camera)"),
        Field("source", "from", "", check_source, "the frames folder, the scene (saddle, …) or the camera"),
        Field("count", "views / grabs", "12", check_int(1, 500, "frames"), "sim: views to render; camera: frames"),
        Field("interval", "interval (s)", "1.0", check_seconds, "camera: seconds between grabs"),
        Field("machine", "machine profile", machine, check_profile,
              "a machine profile TOML (empty: the default); offered: the one this UI runs with"),
    ], "make the job")


__all__ = ["Field", "FieldForm", "grab_form", "new_job_form"]
