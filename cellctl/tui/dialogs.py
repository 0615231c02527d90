"""Modal dialogs: a yes/no confirmation, and a stage's parameter form that validates each field."""

from __future__ import annotations

from typing import Any

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.screen import ModalScreen
from textual.validation import ValidationResult, Validator
from textual.widgets import Button, Input, Label, Static


class Confirm(ModalScreen[bool]):
    """Ask; ``y`` / the first button answers yes, ``n`` / escape no."""

    DEFAULT_CSS = """
    Confirm { align: center middle; }
    Confirm > Vertical { width: 64; height: auto; border: thick $warning; padding: 1 2; background: $surface; }
    Confirm Horizontal { height: auto; margin-top: 1; }
    Confirm Button { margin-right: 2; }
    """
    BINDINGS = [Binding("y", "answer(True)", "yes"), Binding("n,escape", "answer(False)", "no")]

    def __init__(self, question: str, yes: str = "yes (y)", no: str = "no (n)") -> None:
        super().__init__()
        self.question, self.yes, self.no = question, yes, no

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Static(self.question, id="question")
            with Horizontal():
                yield Button(self.yes, variant="warning", id="yes")
                yield Button(self.no, id="no")

    def on_mount(self) -> None:
        self.query_one("#no", Button).focus()   # the safe answer has focus

    def action_answer(self, yes: bool) -> None:
        self.dismiss(yes)

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss(event.button.id == "yes")


class SpecValidator(Validator):
    """Checks a field against its ParamSpec (kind, bounds, choices) before the job sees it."""

    def __init__(self, spec: Any) -> None:
        super().__init__()
        self.spec = spec

    def validate(self, value: str) -> ValidationResult:
        reason = check_value(self.spec, value)
        return self.success() if reason is None else self.failure(reason)


def check_value(spec: Any, raw: str) -> str | None:
    """None when ``raw`` is valid for ``spec`` (a ParamSpec), else the reason in words."""
    text = raw.strip()
    unit = f" {spec.unit}" if spec.unit else ""
    if spec.kind in ("float", "int"):
        try:
            value = float(text) if spec.kind == "float" else int(text)
        except ValueError:
            return f"{spec.name}: {text!r} is not {'a number' if spec.kind == 'float' else 'a whole number'}"
        if value != value:   # NaN
            return f"{spec.name}: not a number"
        if spec.minimum is not None and value < spec.minimum:
            return f"{spec.name}: {text}{unit} is below the minimum {spec.minimum:g}{unit}"
        if spec.maximum is not None and value > spec.maximum:
            return f"{spec.name}: {text}{unit} is above the maximum {spec.maximum:g}{unit}"
    elif spec.kind == "bool":
        if text.lower() not in ("true", "false", "yes", "no", "1", "0", "on", "off"):
            return f"{spec.name}: give yes or no"
    elif spec.kind == "choice":
        if text not in spec.choices:
            return f"{spec.name}: choose one of {', '.join(spec.choices)}"
    return None


class ParamForm(ModalScreen[bool]):
    """A stage's parameters, one field each. A field is checked against its spec as it is typed and
    given to ``job.set_param`` on enter; a refused value stays at the field with the reason and never
    reaches the job. Escape closes the form.
    """

    DEFAULT_CSS = """
    ParamForm { align: center middle; }
    ParamForm > Vertical { width: 90; height: 80%; border: thick $accent; padding: 0 1; background: $surface; }
    ParamForm .param-row { height: auto; }
    ParamForm .param-name { width: 26; padding-top: 1; }
    ParamForm Input { width: 1fr; }
    ParamForm .param-reason { color: $error; padding-left: 26; height: auto; }
    ParamForm .param-help { color: $text-muted; padding-left: 26; height: auto; }
    """
    BINDINGS = [Binding("escape", "close", "close")]

    def __init__(self, job: Any, stage: str) -> None:
        super().__init__()
        self.job, self.stage = job, stage
        self.specs = {s.name: s for s in job.param_specs(stage)}
        self.changed = False

    def compose(self) -> ComposeResult:
        values = self.job.params(self.stage)
        with Vertical():
            yield Label(f"[b]{self.stage}[/b] parameters — enter applies a field, escape closes")
            with VerticalScroll():
                for name, spec in self.specs.items():
                    with Horizontal(classes="param-row"):
                        unit = f" ({spec.unit})" if spec.unit else ""
                        yield Label(f"{name}{unit}", classes="param-name")
                        yield Input(str(values.get(name, spec.default)), id=f"param-{name}",
                                    validators=[SpecValidator(spec)], validate_on=["changed", "submitted"])
                    yield Static("", classes="param-reason", id=f"reason-{name}")
                    hint = spec.help + (f"  choices: {', '.join(spec.choices)}" if spec.choices else "")
                    yield Static(hint, classes="param-help")

    def _reason(self, name: str, text: str) -> None:
        self.query_one(f"#reason-{name}", Static).update(text)

    def on_input_changed(self, event: Input.Changed) -> None:
        name = (event.input.id or "")[len("param-"):]
        vr = event.validation_result
        self._reason(name, "" if vr is None or vr.is_valid else "; ".join(vr.failure_descriptions))

    def on_input_submitted(self, event: Input.Submitted) -> None:
        name = (event.input.id or "")[len("param-"):]
        vr = event.validation_result
        if vr is not None and not vr.is_valid:
            self._reason(name, "refused: " + "; ".join(vr.failure_descriptions))
            return
        from cellctl.errors import CellError

        try:
            value = self.job.set_param(self.stage, name, event.value)
        except CellError as err:   # ParamError: the job's own check (e.g. a rule across fields)
            self._reason(name, f"refused: {getattr(err, 'reason', None) or err}")
            return
        self.changed = True
        self._reason(name, f"set to {value}")

    def action_close(self) -> None:
        self.dismiss(self.changed)
