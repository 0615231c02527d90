"""GRBL 1.1 driver: pure protocol core (program lines, character window, responses, status
reports) and the link over a serial port, pty or pyserial URL."""

from drivers.grbl.link import GrblLink
from drivers.grbl.program import (MAX_LINE_CHARS, ProgramLine, clean_program, count_program, needs_sync,
                                  program_checksum, read_program)
from drivers.grbl.responses import RT, Kind, Response, override_bytes, parse_response
from drivers.grbl.status import StatusReport, StatusTracker, parse_status
from drivers.grbl.transport import HandlerTransport, SerialTransport, Transport, open_transport
from drivers.grbl.window import CharWindow

__all__ = ["GrblLink", "ProgramLine", "clean_program", "read_program", "count_program", "program_checksum",
           "needs_sync", "MAX_LINE_CHARS", "RT", "Kind", "Response", "parse_response", "override_bytes",
           "StatusReport", "StatusTracker", "parse_status", "Transport", "SerialTransport", "HandlerTransport",
           "open_transport", "CharWindow"]
