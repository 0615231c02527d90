"""The TUI tests draw pictures with half-block characters whatever terminal runs them (stable snapshots)."""

import os

os.environ["CELLCTL_TUI_PICTURES"] = "halfcell"
