"""The operator's screens, one per stage area, each reachable by a key shown in the footer."""

from cellctl.tui.screens.capture import CaptureScreen
from cellctl.tui.screens.cut import CutScreen
from cellctl.tui.screens.flatten import FlattenScreen
from cellctl.tui.screens.job import JobScreen
from cellctl.tui.screens.model import ModelScreen
from cellctl.tui.screens.toolpath import ToolpathScreen

#: screen name -> (key, class); the order of the footer
SCREENS = {"job": ("1", JobScreen), "capture": ("2", CaptureScreen), "model": ("3", ModelScreen),
           "flatten": ("4", FlattenScreen), "toolpath": ("5", ToolpathScreen), "cut": ("6", CutScreen)}

__all__ = ["SCREENS", "JobScreen", "CaptureScreen", "ModelScreen", "FlattenScreen", "ToolpathScreen", "CutScreen"]
