"""The terminal UI (Textual). It holds a MachineController, never a driver."""

from cellctl.tui.app import CellApp

__all__ = ["CellApp"]
