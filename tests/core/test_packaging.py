"""Installation hygiene: the licence is an SPDX expression (PEP 639), which setuptools >= 77 reads
without the deprecation warning it gives for the old ``{ text = ... }`` table."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_project_license_is_an_spdx_string() -> None:
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert data["project"]["license"] == "MIT"
    assert not any(c.startswith("License ::") for c in data["project"].get("classifiers", []))
    assert any(r.replace(" ", "").startswith("setuptools>=77") for r in data["build-system"]["requires"])
