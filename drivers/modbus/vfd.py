"""Spindle VFD control over Modbus RTU (H100-style map, as grblHAL's ``vfd/h100.c``).

Run forward / reverse / stop are coils 0x49 / 0x4A / 0x4B (FC05); the set frequency is holding
register 0x0201 in 0.1 Hz (FC06); the output frequency is input register 0x0000 in 0.1 Hz (FC04).
Speeds in rpm (``rpm_per_hz`` converts: 60 for a 2-pole motor), times in s.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cellctl.errors import ConfigError, DeviceTimeout
from cellctl.tomlfile import read_toml
from drivers.modbus.link import ModbusLink

COIL_FORWARD, COIL_REVERSE, COIL_STOP = 0x49, 0x4A, 0x4B
REG_SET_FREQ, REG_OUT_FREQ = 0x0201, 0x0000


@dataclass(frozen=True)
class VfdConfig:
    """Where the VFD is and when it counts as at speed: within ``tolerance`` (fraction) or ``min_rpm``."""

    url: str
    rpm_per_hz: float = 60.0
    tolerance: float = 0.03
    min_rpm: float = 30.0
    timeout: float = 20.0


def load_vfd_config(path: str | Path) -> VfdConfig | None:
    """The ``[spindle]`` table of a TOML file (``vfd = "rtu://...?id=2"``); None when it has none."""
    data, _ = read_toml(path, "spindle settings")
    return vfd_config(data.get("spindle") or {}, str(path))


def vfd_config(sec: dict[str, Any], source: str = "<dict>") -> VfdConfig | None:
    """A VFD config from a parsed ``[spindle]`` table; None when it names no ``vfd``."""
    if not sec or "vfd" not in sec:
        return None
    unknown = set(sec) - {"vfd", "rpm_per_hz", "tolerance", "min_rpm", "timeout"}
    if unknown:
        raise ConfigError(f"{source}: [spindle] unknown key(s) {', '.join(sorted(unknown))}")
    try:
        cfg = VfdConfig(str(sec["vfd"]), float(sec.get("rpm_per_hz", 60.0)), float(sec.get("tolerance", 0.03)),
                        float(sec.get("min_rpm", 30.0)), float(sec.get("timeout", 20.0)))
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{source}: [spindle] bad value: {err}") from err
    if cfg.rpm_per_hz <= 0 or cfg.timeout <= 0 or not 0 < cfg.tolerance < 1:
        raise ConfigError(f"{source}: [spindle] rpm_per_hz and timeout must be positive, tolerance in (0, 1)")
    return cfg


class VfdSpindle:
    """Commands one VFD and reports whether it has reached the commanded speed."""

    def __init__(self, link: ModbusLink, config: VfdConfig) -> None:
        self.link = link
        self.config = config
        self.target_rpm = 0.0
        self.direction = 0

    def set(self, rpm: float, direction: int) -> None:
        """Run at ``rpm`` forward (+1) or reverse (-1), or stop (0)."""
        self.direction = direction if rpm > 0 else 0
        self.target_rpm = abs(rpm) if self.direction else 0.0
        if self.direction:
            freq = int(round(self.target_rpm / self.config.rpm_per_hz * 10.0))
            self.link.write(REG_SET_FREQ, [freq])
            self.link.write_coil(COIL_FORWARD if self.direction > 0 else COIL_REVERSE, True)
        else:
            self.link.write_coil(COIL_STOP, True)

    def output_rpm(self) -> float:
        """Speed the VFD reports (unsigned rpm)."""
        return self.link.read(REG_OUT_FREQ, 1, function=4)[0] / 10.0 * self.config.rpm_per_hz

    def at_speed(self) -> bool:
        """True once the reported speed is within tolerance of the target (or stopped, for a stop)."""
        rpm = self.output_rpm()
        band = max(self.config.min_rpm, self.config.tolerance * self.target_rpm)
        return abs(rpm - self.target_rpm) <= band

    def wait_at_speed(self, timeout: float | None = None, poll: float = 0.05) -> float:
        """Block until at speed; the seconds it took. DeviceTimeout naming the speeds otherwise."""
        t0 = time.monotonic()
        limit = self.config.timeout if timeout is None else timeout
        while not self.at_speed():
            if time.monotonic() - t0 > limit:
                raise DeviceTimeout(f"{self.link.spec}: spindle at {self.output_rpm():.0f} rpm, not "
                                    f"{self.target_rpm:.0f} rpm after {limit:g} s")
            time.sleep(poll)
        return time.monotonic() - t0
