"""Modbus register-map profiles: how a motion controller lays out blocks, commands and status.

A register map is configuration (TOML, see ``cellctl/profiles/modbus_default.toml`` and
docs/modbus.md), read by both the Modbus driver and the Modbus cutter simulator. Everything here is
pure: dataclasses and functions over lists of 16-bit register values.

Units: positions and arc centres mm (machine coordinates), feed mm/min, dwell s. A field's
engineering value is ``register value * scale``.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cellctl.errors import ConfigError
from cellctl.tomlfile import read_toml

TYPES = {"u16": (1, "H"), "i16": (1, "h"), "u32": (2, "I"), "i32": (2, "i"), "f32": (2, "f")}
BLOCK_KINDS = ("rapid", "line", "arc_cw", "arc_ccw", "dwell", "output")
COMMANDS = ("start", "hold", "resume", "stop", "reset_alarm")
STATES = ("idle", "run", "hold", "held", "alarm")
REQUIRED_BLOCK = ("seq", "kind", "x", "y", "z", "feed", "line")
REQUIRED_STATUS = ("state", "executed", "accepted", "free")
OPTIONAL_STATUS = ("alarm", "write_index", "x", "y", "z", "line", "heartbeat", "spindle", "aux", "capacity")
OPTIONAL_BLOCK = ("aux", "spindle", "cx", "cy", "dwell")


@dataclass(frozen=True)
class Field:
    """One value in registers: ``address`` (absolute, or offset inside a ring slot), type, scale."""

    address: int
    type: str = "u16"
    scale: float = 1.0

    @property
    def width(self) -> int:
        """Number of 16-bit registers the value spans (1 or 2)."""
        return TYPES[self.type][0]


@dataclass(frozen=True)
class MotionBlock:
    """One block as a Modbus controller sees it (machine coordinates).

    ``x, y, z`` end point mm; ``feed`` mm/min (0 for rapids); ``spindle`` S word (rpm or power);
    ``aux`` output bit mask; ``cx, cy`` arc centre mm (XY plane); ``dwell`` s; ``line`` the source
    line of the program.
    """

    kind: str
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    feed: float = 0.0
    spindle: float = 0.0
    aux: int = 0
    line: int = 0
    cx: float = 0.0
    cy: float = 0.0
    dwell: float = 0.0

    @property
    def end(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.z)


@dataclass(frozen=True)
class ControllerStatus:
    """The controller's status registers, decoded. Position mm (machine), ``state`` by name."""

    state: str
    executed: int
    accepted: int
    free: int
    alarm: int = 0
    write_index: int = 0
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    line: int = 0
    heartbeat: int = 0
    spindle: int = 0
    aux: int = 0
    capacity: int = 0


@dataclass(frozen=True)
class RegisterMap:
    """A parsed register-map profile (see module docstring and docs/modbus.md)."""

    name: str
    device_id: int
    word_order: str
    status_function: int
    max_registers_per_write: int
    control: dict[str, Field]
    commands: dict[str, int]
    status: dict[str, Field]
    states: dict[str, int]
    alarms: dict[str, int]
    ring_base: int
    slots: int
    stride: int
    block: dict[str, Field]
    kinds: dict[str, int]
    source: str = "<dict>"
    state_names: dict[int, str] = field(default_factory=dict)
    kind_names: dict[int, str] = field(default_factory=dict)

    @property
    def has_arcs(self) -> bool:
        """True when arcs can be sent as arc blocks (kinds and centre fields exist)."""
        return {"arc_cw", "arc_ccw"} <= set(self.kinds) and {"cx", "cy"} <= set(self.block)

    @property
    def blocks_per_write(self) -> int:
        """How many consecutive slots one FC16 request can carry."""
        return max(1, min(self.slots, self.max_registers_per_write // self.stride))

    def slot_address(self, seq: int) -> int:
        """Address of the ring slot that block number ``seq`` (1-based) goes to."""
        return self.ring_base + ((seq - 1) % self.slots) * self.stride

    def status_span(self) -> tuple[int, int]:
        """(first address, register count) covering every status field: one read gets them all."""
        lo = min(f.address for f in self.status.values())
        hi = max(f.address + f.width for f in self.status.values())
        return lo, hi - lo

    def register_count(self) -> int:
        """Registers a controller must hold: address 0 up to the end of the ring."""
        ends = [f.address + f.width for f in (*self.control.values(), *self.status.values())]
        return max([*ends, self.ring_base + self.slots * self.stride])


# --- values ---------------------------------------------------------------------------------

def encode_value(value: float, fld: Field, word_order: str = "big", what: str = "value") -> list[int]:
    """Registers for an engineering value (``value / scale`` rounded); ConfigError when out of range."""
    width, code = TYPES[fld.type]
    if code == "f":
        raw: float | int = value / fld.scale
    else:
        raw = round(value / fld.scale)
        bits = 16 * width
        lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if code.islower() else (0, (1 << bits) - 1)
        if not lo <= raw <= hi:
            raise ConfigError(f"{what} = {value:g} does not fit a {fld.type} at scale {fld.scale:g}")
    data = struct.pack(">" + code, raw)
    regs = [int.from_bytes(data[i:i + 2], "big") for i in range(0, len(data), 2)]
    return regs[::-1] if word_order == "little" else regs


def decode_value(regs: list[int], fld: Field, word_order: str = "big") -> float:
    """Engineering value of the registers of one field (``register value * scale``)."""
    width, code = TYPES[fld.type]
    words = list(regs[:width])
    if word_order == "little":
        words = words[::-1]
    raw = struct.unpack(">" + code, b"".join(int(w & 0xFFFF).to_bytes(2, "big") for w in words))[0]
    return raw * fld.scale


def quantize(block: MotionBlock, rmap: RegisterMap) -> MotionBlock:
    """The block exactly as the controller will decode it (values rounded to the map's scales)."""
    return decode_block(encode_block(block, 1, rmap), rmap)[1]


# --- blocks ---------------------------------------------------------------------------------

def encode_block(block: MotionBlock, seq: int, rmap: RegisterMap) -> list[int]:
    """The ``stride`` registers of one ring slot holding ``block`` with sequence number ``seq``."""
    if block.kind not in rmap.kinds:
        raise ConfigError(f"{rmap.source}: register map has no block kind {block.kind!r} (line {block.line})")
    regs = [0] * rmap.stride
    values: dict[str, float] = {
        "seq": seq, "kind": rmap.kinds[block.kind], "aux": block.aux, "x": block.x, "y": block.y,
        "z": block.z, "feed": block.feed, "spindle": block.spindle, "cx": block.cx, "cy": block.cy,
        "dwell": block.dwell, "line": block.line,
    }
    for name, fld in rmap.block.items():
        words = encode_value(values[name], fld, rmap.word_order, f"line {block.line}: {name}")
        regs[fld.address:fld.address + fld.width] = words
    return regs


def decode_block(regs: list[int], rmap: RegisterMap) -> tuple[int, MotionBlock]:
    """(seq, block) from the registers of one ring slot; unknown kinds decode as ``"unknown"``."""
    vals = {name: decode_value(regs[f.address:f.address + f.width], f, rmap.word_order)
            for name, f in rmap.block.items()}
    kind = rmap.kind_names.get(int(vals["kind"]), "unknown")
    blk = MotionBlock(
        kind=kind, x=vals["x"], y=vals["y"], z=vals["z"], feed=vals["feed"],
        spindle=vals.get("spindle", 0.0), aux=int(vals.get("aux", 0)), line=int(vals["line"]),
        cx=vals.get("cx", 0.0), cy=vals.get("cy", 0.0), dwell=vals.get("dwell", 0.0),
    )
    return int(vals["seq"]), blk


# --- status ---------------------------------------------------------------------------------

def decode_status(regs: list[int], rmap: RegisterMap, start: int | None = None) -> ControllerStatus:
    """Status from the registers read at ``status_span()`` (``start`` defaults to its first address)."""
    base = rmap.status_span()[0] if start is None else start

    def val(name: str) -> float:
        f = rmap.status.get(name)
        if f is None:
            return 0.0
        return decode_value(regs[f.address - base:f.address - base + f.width], f, rmap.word_order)

    code = int(val("state"))
    return ControllerStatus(
        state=rmap.state_names.get(code, f"unknown({code})"), executed=int(val("executed")),
        accepted=int(val("accepted")), free=int(val("free")), alarm=int(val("alarm")),
        write_index=int(val("write_index")), position=(val("x"), val("y"), val("z")),
        line=int(val("line")), heartbeat=int(val("heartbeat")), spindle=int(val("spindle")),
        aux=int(val("aux")), capacity=int(val("capacity")),
    )


def encode_status(status: ControllerStatus, rmap: RegisterMap) -> dict[int, list[int]]:
    """{address: registers} for every status field of the map (for a controller to publish)."""
    values = {
        "state": rmap.states[status.state], "executed": status.executed, "accepted": status.accepted,
        "free": status.free, "alarm": status.alarm, "write_index": status.write_index,
        "x": status.position[0], "y": status.position[1], "z": status.position[2], "line": status.line,
        "heartbeat": status.heartbeat, "spindle": status.spindle, "aux": status.aux,
        "capacity": status.capacity,
    }
    return {f.address: encode_value(values[name], f, rmap.word_order, f"status {name}")
            for name, f in rmap.status.items()}


# --- loading --------------------------------------------------------------------------------

def _field(value: Any, what: str, key: str) -> Field:
    if not isinstance(value, dict):
        raise ConfigError(f"{what}: expected {{ {key} = N, type = ..., scale = ... }}, got {value!r}")
    unknown = set(value) - {key, "type", "scale"}
    if unknown or key not in value:
        raise ConfigError(f"{what}: needs '{key}' and may have 'type', 'scale' (got {sorted(value)})")
    typ = value.get("type", "u16")
    if typ not in TYPES:
        raise ConfigError(f"{what}: type must be one of {', '.join(TYPES)}, got {typ!r}")
    addr, scale = value[key], value.get("scale", 1.0)
    if not isinstance(addr, int) or not 0 <= addr <= 65535:
        raise ConfigError(f"{what}: {key} must be an integer 0..65535, got {addr!r}")
    if not isinstance(scale, (int, float)) or not math.isfinite(scale) or scale <= 0:
        raise ConfigError(f"{what}: scale must be a positive number, got {scale!r}")
    return Field(addr, typ, float(scale))


def _codes(data: dict[str, Any], section: str, names: tuple[str, ...], required: tuple[str, ...],
           source: str) -> dict[str, int]:
    sec = data.get(section, {})
    unknown = set(sec) - set(names)
    if unknown:
        raise ConfigError(f"{source}: [{section}] unknown name(s) {', '.join(sorted(unknown))}")
    missing = [n for n in required if n not in sec]
    if missing:
        raise ConfigError(f"{source}: [{section}] missing {', '.join(missing)}")
    if not all(isinstance(v, int) and 0 <= v <= 65535 for v in sec.values()):
        raise ConfigError(f"{source}: [{section}] values must be integers 0..65535")
    if len(set(sec.values())) != len(sec):
        raise ConfigError(f"{source}: [{section}] two names share one value")
    return dict(sec)


def _check_overlap(fields: dict[str, Field], what: str) -> None:
    used: dict[int, str] = {}
    for name, f in fields.items():
        for a in range(f.address, f.address + f.width):
            if a in used:
                raise ConfigError(f"{what}: {name} overlaps {used[a]} at register {a}")
            used[a] = name


def regmap_from_dict(data: dict[str, Any], source: str = "<dict>") -> RegisterMap:
    """Build and validate a register map from parsed TOML; errors name the file and the key."""
    known = {"device", "control", "commands", "status", "states", "alarms", "ring", "block", "kinds"}
    unknown = set(data) - known
    if unknown:
        raise ConfigError(f"{source}: unknown section(s) {', '.join(sorted(unknown))}")
    dev, ring = data.get("device", {}), data.get("ring", {})
    control = {k: _field(v, f"{source}: control.{k}", "address") for k, v in data.get("control", {}).items()}
    if "command" not in control or set(control) - {"command", "job"}:
        raise ConfigError(f"{source}: [control] needs 'command' and may have 'job'")
    status = {k: _field(v, f"{source}: status.{k}", "address") for k, v in data.get("status", {}).items()}
    block = {k: _field(v, f"{source}: block.{k}", "offset") for k, v in data.get("block", {}).items()}
    for sec, fields, req, opt in (("status", status, REQUIRED_STATUS, OPTIONAL_STATUS),
                                  ("block", block, REQUIRED_BLOCK, OPTIONAL_BLOCK)):
        missing = [n for n in req if n not in fields]
        extra = set(fields) - set(req) - set(opt)
        if missing or extra:
            raise ConfigError(f"{source}: [{sec}] missing {missing or 'nothing'}, unknown {sorted(extra) or 'nothing'}")
    try:
        rmap = RegisterMap(
            name=str(dev.get("name", source)), device_id=int(dev.get("device_id", 1)),
            word_order=str(dev.get("word_order", "big")), status_function=int(dev.get("status_function", 3)),
            max_registers_per_write=int(dev.get("max_registers_per_write", 123)),
            control=control, commands=_codes(data, "commands", COMMANDS, COMMANDS, source),
            status=status, states=_codes(data, "states", STATES, STATES, source),
            alarms={k: int(v) for k, v in data.get("alarms", {}).items()},
            ring_base=int(ring["base"]), slots=int(ring["slots"]), stride=int(ring["stride"]),
            block=block, kinds=_codes(data, "kinds", BLOCK_KINDS, ("rapid", "line"), source), source=source,
        )
    except KeyError as err:
        raise ConfigError(f"{source}: [ring] missing {err}") from err
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{source}: bad value: {err}") from err
    if rmap.word_order not in ("big", "little"):
        raise ConfigError(f"{source}: device.word_order must be 'big' or 'little'")
    if rmap.status_function not in (3, 4):
        raise ConfigError(f"{source}: device.status_function must be 3 or 4")
    if not 1 <= rmap.device_id <= 247:
        raise ConfigError(f"{source}: device.device_id must be 1..247")
    if rmap.slots < 1 or rmap.stride < 1:
        raise ConfigError(f"{source}: ring.slots and ring.stride must be positive")
    if not 1 <= rmap.max_registers_per_write <= 123:
        raise ConfigError(f"{source}: device.max_registers_per_write must be 1..123 (FC16 limit)")
    if rmap.stride > rmap.max_registers_per_write:
        raise ConfigError(f"{source}: ring.stride {rmap.stride} exceeds one write ({rmap.max_registers_per_write})")
    if rmap.register_count() > 65536:
        raise ConfigError(f"{source}: the ring ends past register 65535")
    _check_overlap(block, f"{source}: [block]")
    for name, f in block.items():
        if f.address + f.width > rmap.stride:
            raise ConfigError(f"{source}: block.{name} ends past the slot stride {rmap.stride}")
    absolute = {**{f"control.{k}": v for k, v in control.items()}, **{f"status.{k}": v for k, v in status.items()}}
    absolute["ring"] = Field(rmap.ring_base, "u16")
    _check_overlap(absolute, source)
    ring_end = rmap.ring_base + rmap.slots * rmap.stride
    for name, f in absolute.items():
        if name != "ring" and rmap.ring_base <= f.address < ring_end:
            raise ConfigError(f"{source}: {name} at {f.address} lies inside the ring {rmap.ring_base}..{ring_end - 1}")
    lo, count = rmap.status_span()
    if count > 125:
        raise ConfigError(f"{source}: status fields span {count} registers; one read takes at most 125")
    object.__setattr__(rmap, "state_names", {v: k for k, v in rmap.states.items()})
    object.__setattr__(rmap, "kind_names", {v: k for k, v in rmap.kinds.items()})
    return rmap


def load_regmap(path: str | Path | None = None) -> RegisterMap:
    """Load a register-map profile (TOML); ``None`` gives the default map the simulator implements."""
    data, source = read_toml(path, "Modbus register map", default="modbus_default.toml")
    return regmap_from_dict(data, source)
