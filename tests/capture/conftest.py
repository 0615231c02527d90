"""Shared synthetic sessions for the capture tests (rendered once per test session, small)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from simulators.camera.simulator import SimSettings, simulate

SMALL = (1536, 1024)


def _session(tmp_path_factory: pytest.TempPathFactory, name: str, **kw) -> Path:
    out = tmp_path_factory.mktemp(name)
    simulate(out, SimSettings(**kw))
    return out


@pytest.fixture(scope="session")
def saddle_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Saddle scene, 3 views and 8 ChArUco frames at 1536x1024."""
    return _session(tmp_path_factory, "saddle", scene="saddle", views=3, seed=1, resolution=SMALL, calib_views=8)


@pytest.fixture(scope="session")
def spurious_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Sculpture scene with 30 % spurious blobs, 2 views, no calibration frames."""
    return _session(tmp_path_factory, "spurious", scene="sculpture", views=2, seed=2, resolution=SMALL,
                    calib_views=0, spurious=0.3)


def load_truth(folder: Path) -> dict:
    with open(folder / "truth.json", encoding="utf-8") as fh:
        return json.load(fh)


@pytest.fixture()
def truth_of():
    return load_truth


@pytest.fixture(autouse=True)
def _restore_logging():
    """``cellctl.cli.main`` installs handlers on the root logger bound to the captured stderr; undo them."""
    import logging

    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    yield
    root.handlers[:] = handlers
    root.setLevel(level)
