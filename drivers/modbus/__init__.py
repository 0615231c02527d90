"""Modbus links (``tcp://HOST:PORT``, ``rtu://PATH?baud=19200&parity=N&id=1``), streaming motion blocks
into a controller's ring by its registers, and the registers of a VFD spindle. The link layer only:
the machine backends that use it live in :mod:`cellctl.machine` (``modbus.py``, ``spindle_gate.py``).
See docs/modbus.md."""

from drivers.modbus.link import ModbusExceptionResponse, ModbusLink
from drivers.modbus.streamer import JobOrigin, ModbusStreamer, StreamReport
from drivers.modbus.url import LinkSpec, parse_link_url
from drivers.modbus.vfd import VfdConfig, VfdSpindle, load_vfd_config

__all__ = ["ModbusLink", "ModbusExceptionResponse", "JobOrigin", "ModbusStreamer", "StreamReport", "LinkSpec",
           "parse_link_url", "VfdConfig", "VfdSpindle", "load_vfd_config"]
