"""The one exception tree of cellctl.

Every error the application raises derives from :class:`CellError`; library
errors are translated at the boundary with ``raise CellError(...) from err``.
Where a builtin fits, the class derives from it too, so ``except TimeoutError``
and ``except ValueError`` keep working for callers that do not know cellctl.

The CLI and the TUI show ``str(err)`` as one line and exit non-zero; a message
should therefore say *what* is wrong and *where* (file, line, entity, port).
"""

from __future__ import annotations


class CellError(Exception):
    """Root of every cellctl error. ``str()`` is a one-line operator message."""

    #: process exit status the CLI uses for this kind of error
    exit_code: int = 1


class ConfigError(CellError, ValueError):
    """A bad machine profile, settings file or command-line combination."""

    exit_code = 2


class DeviceError(CellError):
    """Something went wrong talking to a device (CNC controller, camera, VFD)."""

    exit_code = 3


class DeviceTimeout(DeviceError, TimeoutError):
    """A device did not answer within its deadline."""


class LinkLost(DeviceError, ConnectionError):
    """The link to a device vanished (EIO, port gone, no status reply)."""


class ControllerAlarm(DeviceError):
    """The controller raised an alarm; nothing moves until the operator re-arms."""

    def __init__(self, message: str, code: int | None = None) -> None:
        super().__init__(message)
        self.code = code


class GcodeError(CellError, ValueError):
    """A G-code program or line is invalid (names the source line)."""

    def __init__(self, message: str, line: int | None = None, code: int | None = None) -> None:
        super().__init__(message)
        self.line = line
        self.code = code


class EnvelopeError(GcodeError):
    """A move would leave the machine's travel envelope."""


class DxfError(CellError, ValueError):
    """A DXF file is unreadable or its geometry cannot be used (names the entity)."""


class GeometryError(CellError, ValueError):
    """Geometry that cannot be processed: degenerate, self-intersecting, non-manifold."""


class CaptureError(CellError):
    """Frames or calibration data that cannot be used."""


class JournalError(CellError):
    """A job journal that is missing, corrupt or does not match the program."""


__all__ = [
    "CellError",
    "ConfigError",
    "DeviceError",
    "DeviceTimeout",
    "LinkLost",
    "ControllerAlarm",
    "GcodeError",
    "EnvelopeError",
    "DxfError",
    "GeometryError",
    "CaptureError",
    "JournalError",
]
