"""Open the machine a profile describes: GRBL on a serial port / pty / pyserial URL, or a Modbus cutter
on ``tcp://`` / ``rtu://``, gated by a Modbus VFD when the profile's ``[spindle]`` names one.

The kind comes from the link: a ``tcp://`` or ``rtu://`` URL is a Modbus controller; otherwise the
profile's ``controller`` decides. An option that does not apply to the kind is refused with a one-line
:class:`ConfigError` saying why; the ones that do are honoured (GRBL: baud, RX buffer, status timeout;
Modbus: RTU baud, status timeout, register map). Times s.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from cellctl.errors import ConfigError
from cellctl.machine.backend import MachineBackend
from cellctl.profile import MachineProfile

MODBUS_SCHEMES = ("tcp://", "rtu://")


def is_modbus_url(url: str) -> bool:
    """True for a Modbus link address (``tcp://HOST:PORT``, ``rtu://PATH?...``)."""
    return url.startswith(MODBUS_SCHEMES)


def backend_kind(profile: MachineProfile, url: str | None = None) -> str:
    """``"grbl"`` or ``"modbus"`` for this profile and link; ConfigError when they disagree."""
    where = url or profile.port
    if is_modbus_url(where):
        return "modbus"
    if profile.controller == "modbus":
        raise ConfigError(f"{where}: not a Modbus link (tcp://HOST:PORT or rtu://PATH?baud=N), but the machine "
                          f"profile {profile.source} says controller = \"modbus\"")
    return "grbl"


def open_backend(profile: MachineProfile, *, url: str | None = None, baud: int | None = None,
                 rx_size: int | None = None, status_timeout: float | None = None,
                 regmap: str | Path | None = None) -> MachineBackend:
    """The backend for ``profile`` (not yet connected: a :class:`MachineController` connects it).

    ``url`` overrides the profile's port; ``baud`` the serial (GRBL, Modbus RTU) baud rate; ``rx_size``
    the GRBL RX buffer (bytes); ``status_timeout`` s without an answer before the link counts as lost;
    ``regmap`` a Modbus register-map TOML.
    """
    where = url or profile.port
    kind = backend_kind(profile, url)
    if status_timeout is not None and status_timeout <= 0:
        raise ConfigError(f"status timeout must be positive (s), got {status_timeout:g}")
    if baud is not None and baud <= 0:
        raise ConfigError(f"baud must be positive, got {baud}")
    if kind == "modbus":
        return _open_modbus(profile, where, baud, rx_size, status_timeout, regmap)
    if regmap is not None:
        raise ConfigError(f"a register map ({regmap}) is for a Modbus controller; {where} is a GRBL port")
    if rx_size is not None and rx_size < 16:
        raise ConfigError(f"rx size must be at least 16 bytes (Grbl 128, grblHAL 1024), got {rx_size}")
    from cellctl.machine.grbl import GrblMachine

    machine: MachineBackend = GrblMachine(where, baud or profile.baud, rx_size=rx_size or profile.rx_buffer,
                                          status_timeout=status_timeout if status_timeout is not None else 3.0)
    return _with_vfd(machine, profile)


def _open_modbus(profile: MachineProfile, url: str, baud: int | None, rx_size: int | None,
                 status_timeout: float | None, regmap: str | Path | None) -> MachineBackend:
    from cellctl.machine.modbus import ModbusMachine
    from cellctl.modbus_profiles import load_regmap
    from drivers.modbus.link import ModbusLink
    from drivers.modbus.url import parse_link_url

    if rx_size is not None:
        raise ConfigError(f"rx size does not apply to {url}: a Modbus cutter has no serial RX buffer "
                          "(its ring of blocks is in the register map)")
    spec = parse_link_url(url)
    if baud is not None:
        if spec.kind == "tcp":
            raise ConfigError(f"baud does not apply to {url}: Modbus TCP has no baud rate")
        spec = replace(spec, baud=baud)
    if profile.spindle.get("vfd"):
        raise ConfigError(f"{profile.source}: [spindle] vfd gates a GRBL machine; a Modbus cutter switches its "
                          "spindle with its own output blocks")
    rmap = load_regmap(regmap)
    link = ModbusLink(spec, device_id=rmap.device_id)
    return ModbusMachine(url, rmap, profile, link=link, status_timeout=status_timeout)


def _with_vfd(machine: MachineBackend, profile: MachineProfile) -> MachineBackend:
    """The machine, gated by a Modbus VFD when the profile's ``[spindle]`` names one: M3/M4/M5 and S
    then drive the VFD and the stream waits until the spindle is at speed."""
    from drivers.modbus.vfd import vfd_config

    cfg = vfd_config(profile.spindle, profile.source)
    if cfg is None:
        return machine
    from cellctl.machine.spindle_gate import VfdGatedMachine
    from drivers.modbus import ModbusLink, VfdSpindle

    return VfdGatedMachine(machine, VfdSpindle(ModbusLink(cfg.url), cfg))


__all__ = ["open_backend", "backend_kind", "is_modbus_url", "MODBUS_SCHEMES"]
