"""The Modbus cutter simulator: a motion controller with a block ring (and optionally an H100 VFD) on a
real pymodbus server, TCP on 127.0.0.1 or RTU on a paced pty pair. See docs/modbus.md."""

from simulators.modbus.cutter import CutterModel
from simulators.modbus.line import VirtualLine
from simulators.modbus.server import Faults, ModbusCutterSimulator, SimConfig, free_tcp_port
from simulators.modbus.vfd import VfdModel

__all__ = ["CutterModel", "VirtualLine", "Faults", "ModbusCutterSimulator", "SimConfig", "free_tcp_port", "VfdModel"]
