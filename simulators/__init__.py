"""Devices in software: a GRBL controller on a pty, a Modbus cutter, a synthetic camera."""
