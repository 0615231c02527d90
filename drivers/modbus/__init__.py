"""Modbus links (``tcp://HOST:PORT``, ``rtu://PATH?baud=19200&parity=N&id=1``), streaming motion blocks
into a controller's ring, the ``ModbusMachine`` backend for ``MachineController``, and VFD spindle
control. See docs/modbus.md."""

from drivers.modbus.link import ModbusExceptionResponse, ModbusLink
from drivers.modbus.machine import ModbusMachine
from drivers.modbus.program import ModbusProgram, program_blocks
from drivers.modbus.spindle_gate import VfdGatedMachine
from drivers.modbus.streamer import JobOrigin, ModbusStreamer, StreamReport
from drivers.modbus.url import LinkSpec, parse_link_url
from drivers.modbus.vfd import VfdConfig, VfdSpindle, load_vfd_config

__all__ = ["ModbusLink", "ModbusExceptionResponse", "ModbusMachine", "ModbusProgram", "program_blocks",
           "VfdGatedMachine", "JobOrigin", "ModbusStreamer", "StreamReport", "LinkSpec", "parse_link_url",
           "VfdConfig", "VfdSpindle", "load_vfd_config"]
