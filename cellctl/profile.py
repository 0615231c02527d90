"""Machine profile shared by the CAM and streaming stages.

A profile (TOML, see ``cellctl/profiles/default.toml``) says which controller
drives the machine and where, its travel envelope in machine coordinates (mm),
its kinematic limits (mm/min, mm/s^2), where the job's work origin sits and how
the cutter works. The default profile matches the GRBL simulator, whose own
defaults are Grbl 1.1h's factory settings.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from cellctl.errors import ConfigError
from cellctl.tomlfile import read_toml

CUTTER_MODES = ("knife", "laser", "plasma", "router")
CONTROLLERS = ("grbl", "modbus")
AXES = "XYZ"


@dataclass(frozen=True)
class Envelope:
    """Travel limits per axis in machine coordinates, mm (min, max)."""

    x: tuple[float, float] = (-200.0, 0.0)
    y: tuple[float, float] = (-200.0, 0.0)
    z: tuple[float, float] = (-200.0, 0.0)

    def limits(self) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        return (self.x, self.y, self.z)

    def contains(self, point: tuple[float, float, float] | list[float], tol: float = 1e-6) -> bool:
        """True when a machine-coordinate point (mm) lies inside the envelope."""
        return all(lo - tol <= p <= hi + tol for p, (lo, hi) in zip(point, self.limits()))

    def violations(self, point: tuple[float, float, float] | list[float], tol: float = 1e-6) -> list[str]:
        """Human-readable list of the axes a machine-coordinate point leaves, e.g. ``['X 12.000 > 0.000']``."""
        out = []
        for axis, p, (lo, hi) in zip(AXES, point, self.limits()):
            if p < lo - tol:
                out.append(f"{axis} {p:.3f} < {lo:.3f}")
            elif p > hi + tol:
                out.append(f"{axis} {p:.3f} > {hi:.3f}")
        return out


@dataclass(frozen=True)
class Kinematics:
    """Per-axis limits: max rate (mm/min), acceleration (mm/s^2); GRBL $11 and $12 (mm)."""

    max_rate: tuple[float, float, float] = (500.0, 500.0, 500.0)
    acceleration: tuple[float, float, float] = (10.0, 10.0, 10.0)
    junction_deviation: float = 0.010
    arc_tolerance: float = 0.002
    planner_blocks: int = 15


@dataclass(frozen=True)
class Cutter:
    """How the tool cuts. Lengths mm, feeds mm/min, ``pierce_delay`` s."""

    mode: str = "knife"
    feed: float = 400.0
    plunge_feed: float = 200.0
    cut_z: float = -1.0
    pass_depth: float = 1.0
    spindle: float = 1000.0
    pierce_delay: float = 0.0
    kerf: float = 0.0


@dataclass(frozen=True)
class Material:
    """The sheet the machine cuts. ``kerf`` mm (None: the cutter's), ``stretch_limit`` % (None: not
    given), ``sheet`` (width, height) mm (None: the work area), ``sheet_origin`` the sheet's front-left
    corner in work coordinates (mm)."""

    kerf: float | None = None
    stretch_limit: float | None = None
    sheet: tuple[float, float] | None = None
    sheet_origin: tuple[float, float] = (0.0, 0.0)


def _material(d: dict[str, Any], source: str) -> Material:
    unknown = set(d) - {"kerf", "stretch_limit", "sheet", "sheet_origin"}
    if unknown:
        raise ConfigError(f"{source}: unknown key(s) in [material]: {', '.join(sorted(unknown))}")
    sheet = d.get("sheet")
    if sheet is not None and not (isinstance(sheet, list) and len(sheet) == 2
                                  and all(isinstance(v, (int, float)) and v > 0 for v in sheet)):
        raise ConfigError(f"{source}: material.sheet: expected [width, height] in mm, got {sheet!r}")
    origin = d.get("sheet_origin", [0.0, 0.0])
    if not (isinstance(origin, list) and len(origin) == 2 and all(isinstance(v, (int, float)) for v in origin)):
        raise ConfigError(f"{source}: material.sheet_origin: expected [x, y] in mm, got {origin!r}")
    for key in ("kerf", "stretch_limit"):
        if key in d and (not isinstance(d[key], (int, float)) or d[key] < 0):
            raise ConfigError(f"{source}: material.{key}: expected a number >= 0, got {d[key]!r}")
    return Material(None if "kerf" not in d else float(d["kerf"]),
                    None if "stretch_limit" not in d else float(d["stretch_limit"]),
                    None if sheet is None else (float(sheet[0]), float(sheet[1])),
                    (float(origin[0]), float(origin[1])))


@dataclass(frozen=True)
class MachineProfile:
    """Everything the CAM and streaming stages need to know about one machine."""

    name: str = "Grbl 1.1h factory defaults (cellctl simulator)"
    controller: str = "grbl"
    port: str = "/tmp/cellctl-grbl"
    baud: int = 115200
    rx_buffer: int = 128
    envelope: Envelope = field(default_factory=Envelope)
    work_origin: tuple[float, float, float] = (-200.0, -200.0, -10.0)
    safe_z: float = 5.0
    #: unit of drawings that carry no $INSUNITS (``[work] default_units``, e.g. "mm"); "" = the DXF rules
    default_units: str = ""
    kinematics: Kinematics = field(default_factory=Kinematics)
    cutter: Cutter = field(default_factory=Cutter)
    #: optional ``[spindle]`` table, e.g. ``vfd = "rtu:///dev/ttyUSB1?baud=19200&id=2"`` (read by drivers.modbus)
    spindle: dict[str, Any] = field(default_factory=dict)
    material: Material = field(default_factory=Material)
    source: str = "<built-in>"

    def to_machine(self, work_point: tuple[float, float, float] | list[float]) -> tuple[float, float, float]:
        """Convert a work-coordinate point (mm, G54 as assumed by the profile) to machine coordinates."""
        return tuple(w + o for w, o in zip(work_point, self.work_origin))  # type: ignore[return-value]

    def work_envelope(self) -> Envelope:
        """The travel envelope expressed in the profile's work coordinates (mm)."""
        lim = [(lo - o, hi - o) for (lo, hi), o in zip(self.envelope.limits(), self.work_origin)]
        return Envelope(*lim)  # type: ignore[arg-type]

    def with_grbl_settings(self, settings: dict[int, float]) -> MachineProfile:
        """Overlay a controller's ``$$`` settings ($11, $12, $110-$112, $120-$122, $130-$132)."""
        k = self.kinematics
        rate = tuple(settings.get(110 + i, k.max_rate[i]) for i in range(3))
        acc = tuple(settings.get(120 + i, k.acceleration[i]) for i in range(3))
        kin = replace(
            k,
            max_rate=rate,  # type: ignore[arg-type]
            acceleration=acc,  # type: ignore[arg-type]
            junction_deviation=settings.get(11, k.junction_deviation),
            arc_tolerance=settings.get(12, k.arc_tolerance),
        )
        env = self.envelope
        if any(130 + i in settings for i in range(3)):
            env = Envelope(*[(-settings.get(130 + i, 200.0), 0.0) for i in range(3)])  # type: ignore[arg-type]
        return replace(self, kinematics=kin, envelope=env)


def _triple(value: Any, what: str) -> tuple[float, float, float]:
    if isinstance(value, (int, float)):
        return (float(value),) * 3  # type: ignore[return-value]
    if not (isinstance(value, list) and len(value) == 3 and all(isinstance(v, (int, float)) for v in value)):
        raise ConfigError(f"{what}: expected a number or a list of 3 numbers, got {value!r}")
    return tuple(float(v) for v in value)  # type: ignore[return-value]


def _pair(value: Any, what: str) -> tuple[float, float]:
    if not (isinstance(value, list) and len(value) == 2 and all(isinstance(v, (int, float)) for v in value)):
        raise ConfigError(f"{what}: expected [min, max] in mm, got {value!r}")
    lo, hi = float(value[0]), float(value[1])
    if lo >= hi:
        raise ConfigError(f"{what}: min {lo} must be below max {hi}")
    return (lo, hi)


def profile_from_dict(data: dict[str, Any], source: str = "<dict>") -> MachineProfile:
    """Build a profile from parsed TOML; missing keys take the defaults, unknown ones are errors."""
    base = MachineProfile()
    known = {"machine", "envelope", "work", "kinematics", "cutter", "spindle", "material"}
    unknown = set(data) - known
    if unknown:
        raise ConfigError(f"{source}: unknown section(s) {', '.join(sorted(unknown))}")
    try:
        m = data.get("machine", {})
        env_d = data.get("envelope", {})
        env = Envelope(
            *(_pair(env_d[a], f"{source}: envelope.{a}") if a in env_d else d
              for a, d in zip("xyz", base.envelope.limits()))
        )
        w = data.get("work", {})
        k = data.get("kinematics", {})
        kin = Kinematics(
            max_rate=_triple(k.get("max_rate", list(base.kinematics.max_rate)), f"{source}: kinematics.max_rate"),
            acceleration=_triple(k.get("acceleration", list(base.kinematics.acceleration)),
                                 f"{source}: kinematics.acceleration"),
            junction_deviation=float(k.get("junction_deviation", base.kinematics.junction_deviation)),
            arc_tolerance=float(k.get("arc_tolerance", base.kinematics.arc_tolerance)),
            planner_blocks=int(k.get("planner_blocks", base.kinematics.planner_blocks)),
        )
        c = data.get("cutter", {})
        cut = Cutter(**{**base.cutter.__dict__, **c})
        prof = MachineProfile(
            name=str(m.get("name", base.name)),
            controller=str(m.get("controller", base.controller)),
            port=str(m.get("port", base.port)),
            baud=int(m.get("baud", base.baud)),
            rx_buffer=int(m.get("rx_buffer", base.rx_buffer)),
            envelope=env,
            work_origin=_triple(w.get("origin", list(base.work_origin)), f"{source}: work.origin"),
            safe_z=float(w.get("safe_z", base.safe_z)),
            default_units=str(w.get("default_units", base.default_units)),
            kinematics=kin,
            cutter=cut,
            spindle=dict(data.get("spindle", {})),
            material=_material(data.get("material", {}), source),
            source=source,
        )
    except TypeError as err:  # unknown key in [cutter]
        raise ConfigError(f"{source}: {err}") from err
    except (KeyError, ValueError) as err:
        if isinstance(err, ConfigError):
            raise
        raise ConfigError(f"{source}: bad value: {err}") from err
    if prof.controller not in CONTROLLERS:
        raise ConfigError(f"{source}: machine.controller must be one of {', '.join(CONTROLLERS)}")
    if prof.cutter.mode not in CUTTER_MODES:
        raise ConfigError(f"{source}: cutter.mode must be one of {', '.join(CUTTER_MODES)}")
    if min(prof.kinematics.max_rate) <= 0 or min(prof.kinematics.acceleration) <= 0:
        raise ConfigError(f"{source}: max_rate and acceleration must be positive")
    return prof


def load_profile(path: str | Path | None = None) -> MachineProfile:
    """Load a machine profile from a TOML file; ``None`` gives the built-in default profile."""
    data, source = read_toml(path, "machine profile", default="default.toml")
    return profile_from_dict(data, source)


def store_work_origin(path: str | Path, origin: tuple[float, float, float]) -> None:
    """Rewrite the ``[work] origin`` of the profile file at ``path`` (machine mm), the rest untouched."""
    from cellctl.fsio import atomic_write_text

    src = Path(path)
    lines = src.read_text().splitlines(keepends=True)
    entry = f"origin = [{origin[0]:.3f}, {origin[1]:.3f}, {origin[2]:.3f}]\n"
    section = None
    for i, raw in enumerate(lines):
        text = raw.strip()
        if text.startswith("["):
            if section == "work":          # [work] without an origin: add it at its end
                lines.insert(i, entry)
                break
            section = text.strip("[] ").split("]")[0]
        elif section == "work" and text.split("=")[0].strip() == "origin":
            comment = raw[raw.index("]") + 1:].strip() if "]" in raw else ""
            lines[i] = entry if not comment.startswith("#") else entry.rstrip("\n") + "   " + comment + "\n"
            break
    else:
        if section == "work":
            lines.append(entry)
        else:
            lines.append(("\n" if lines and not lines[-1].endswith("\n\n") else "") + "[work]\n" + entry)
    atomic_write_text(src, "".join(lines))
    if load_profile(src).work_origin != tuple(round(v, 3) for v in origin):
        raise ConfigError(f"{src}: could not store the work origin")


__all__ = ["store_work_origin", "Envelope", "Kinematics", "Cutter", "Material", "MachineProfile", "load_profile",
           "profile_from_dict", "CUTTER_MODES", "CONTROLLERS"]
