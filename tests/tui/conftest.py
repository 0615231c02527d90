"""The TUI tests draw pictures with half-block characters whatever terminal runs them (stable snapshots)."""

import os

import pytest

os.environ["CELLCTL_TUI_PICTURES"] = "halfcell"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    # textual-image 0.12 still calls Pillow's Image.getdata (deprecated in Pillow 13, works until 14)
    for item in items:
        if "tests/tui/" in str(item.fspath):
            item.add_marker(pytest.mark.filterwarnings(
                "ignore:Image.Image.getdata is deprecated:DeprecationWarning"))
