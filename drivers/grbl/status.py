"""Grbl 1.1 real-time status reports (``<Idle|MPos:...|...>``) parsed into frozen dataclasses.

Every field of interface.md: state and sub-state, ``MPos``/``WPos``, ``WCO``, ``Bf``, ``Ln``,
``F``/``FS``, ``Pn``, ``Ov``, ``A``. ``WCO`` and ``Ov`` appear only intermittently, so
:class:`StatusTracker` remembers them across reports and completes both positions.
Positions in mm (or inches when the controller's ``$13=1``), feeds mm/min, spindle rpm.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from cellctl.errors import DeviceError

Vec3 = tuple[float, float, float]

STATES = ("Idle", "Run", "Hold", "Jog", "Alarm", "Door", "Check", "Home", "Sleep")


@dataclass(frozen=True)
class StatusReport:
    """One status report. Fields absent from the report are ``None`` (or ``""`` for pins/accessories)."""

    state: str
    substate: int | None = None
    mpos: Vec3 | None = None            # machine position, mm
    wpos: Vec3 | None = None            # work position, mm (WPos = MPos - WCO)
    wco: Vec3 | None = None             # work coordinate offset, mm
    planner_free: int | None = None     # Bf: available planner blocks
    rx_free: int | None = None          # Bf: available RX buffer bytes
    line: int | None = None             # Ln: line number being executed
    feed: float | None = None           # F / FS: current feed, mm/min
    spindle: float | None = None        # FS: current spindle speed, rpm
    pins: str | None = None             # Pn: triggered inputs, e.g. "XP"
    overrides: tuple[int, int, int] | None = None   # Ov: feed, rapid, spindle, %
    accessories: str | None = None      # A: S/C spindle, F flood, M mist
    raw: str = ""

    @property
    def full_state(self) -> str:
        """``"Hold:0"`` style state with its sub-state."""
        return self.state if self.substate is None else f"{self.state}:{self.substate}"


def _vec(text: str, field: str, raw: str) -> Vec3:
    parts = text.split(",")
    if len(parts) < 3:
        raise DeviceError(f"malformed status report field {field}:{text} in {raw!r}")
    try:
        x, y, z = (float(p) for p in parts[:3])
    except ValueError as err:
        raise DeviceError(f"malformed status report field {field}:{text} in {raw!r}") from err
    return (x, y, z)


def _ints(text: str, n: int, field: str, raw: str) -> tuple[int, ...]:
    parts = text.split(",")
    try:
        values = tuple(int(float(p)) for p in parts)
    except ValueError as err:
        raise DeviceError(f"malformed status report field {field}:{text} in {raw!r}") from err
    if len(values) != n:
        raise DeviceError(f"status report field {field} needs {n} values, got {text!r} in {raw!r}")
    return values


def parse_status(text: str) -> StatusReport:
    """Parse a status report, with or without its ``<`` ``>``. Raises :class:`DeviceError` when malformed."""
    raw = text.strip()
    body = raw[1:-1] if raw.startswith("<") and raw.endswith(">") else raw
    fields = body.split("|")
    head = fields[0]
    state, _, sub = head.partition(":")
    if state not in STATES:
        raise DeviceError(f"unknown machine state {head!r} in status report {raw!r}")
    try:
        substate = int(sub) if sub else None
    except ValueError as err:
        raise DeviceError(f"bad sub-state {head!r} in status report {raw!r}") from err
    values: dict[str, object] = {"state": state, "substate": substate, "raw": raw}
    for f in fields[1:]:
        name, sep, val = f.partition(":")
        if not sep:
            raise DeviceError(f"malformed status report field {f!r} in {raw!r}")
        if name == "MPos":
            values["mpos"] = _vec(val, name, raw)
        elif name == "WPos":
            values["wpos"] = _vec(val, name, raw)
        elif name == "WCO":
            values["wco"] = _vec(val, name, raw)
        elif name == "Bf":
            values["planner_free"], values["rx_free"] = _ints(val, 2, name, raw)
        elif name == "Ln":
            values["line"] = _ints(val, 1, name, raw)[0]
        elif name == "F":
            values["feed"] = _float(val, name, raw)
        elif name == "FS":
            parts = val.split(",")
            if len(parts) != 2:
                raise DeviceError(f"status report field FS needs 2 values, got {val!r} in {raw!r}")
            values["feed"] = _float(parts[0], name, raw)
            values["spindle"] = _float(parts[1], name, raw)
        elif name == "Pn":
            values["pins"] = val
        elif name == "Ov":
            values["overrides"] = _ints(val, 3, name, raw)
        elif name == "A":
            values["accessories"] = val
        # unknown fields (later firmware) are ignored, as interface.md asks
    if "mpos" not in values and "wpos" not in values:
        raise DeviceError(f"status report without MPos or WPos: {raw!r}")
    return StatusReport(**values)  # type: ignore[arg-type]


def _float(text: str, field: str, raw: str) -> float:
    try:
        return float(text)
    except ValueError as err:
        raise DeviceError(f"malformed status report field {field}:{text} in {raw!r}") from err


class StatusTracker:
    """Completes status reports with what Grbl reports only intermittently.

    Remembers the last ``WCO`` (work offset) and ``Ov``/``A`` (overrides, accessories; ``A``
    absent next to ``Ov`` means all accessories off) and fills in both ``mpos`` and ``wpos``.
    """

    def __init__(self) -> None:
        self.wco: Vec3 | None = None
        self.overrides: tuple[int, int, int] = (100, 100, 100)
        self.accessories: str = ""
        self.pins: str = ""
        self.last: StatusReport | None = None

    def reset(self) -> None:
        """Forget remembered offsets (a controller reset re-sends WCO in its first report)."""
        self.__init__()  # type: ignore[misc]

    def update(self, report: StatusReport) -> StatusReport:
        if report.wco is not None:
            self.wco = report.wco
        if report.overrides is not None:
            self.overrides = report.overrides
            self.accessories = report.accessories or ""
        elif report.accessories is not None:
            self.accessories = report.accessories
        self.pins = report.pins or ""   # Pn is absent when no pin is triggered
        mpos, wpos, wco = report.mpos, report.wpos, self.wco
        if wco is not None:
            if mpos is None and wpos is not None:
                mpos = (wpos[0] + wco[0], wpos[1] + wco[1], wpos[2] + wco[2])
            elif wpos is None and mpos is not None:
                wpos = (mpos[0] - wco[0], mpos[1] - wco[1], mpos[2] - wco[2])
        full = replace(report, mpos=mpos, wpos=wpos, wco=wco, overrides=self.overrides,
                       accessories=self.accessories, pins=self.pins)
        self.last = full
        return full


__all__ = ["StatusReport", "parse_status", "StatusTracker", "STATES"]
