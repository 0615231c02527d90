"""Reading the project's TOML files (machine profiles, register maps, spindle tables).

One place turns a missing file or bad TOML into a one-line :class:`ConfigError` that names it.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from cellctl.errors import ConfigError


def read_toml(path: str | Path | None, what: str, default: str | None = None) -> tuple[dict[str, Any], str]:
    """Parse the TOML file at ``path`` (or the built-in ``cellctl/profiles/<default>`` when ``path`` is None).

    Returns the data and a source label for messages; ``what`` names the kind of file in errors,
    e.g. ``"machine profile"``.
    """
    if path is None:
        if default is None:
            raise ConfigError(f"no {what} given")
        text = resources.files("cellctl.profiles").joinpath(default).read_text()
        source = f"default {what}"
    else:
        try:
            text = Path(path).read_text()
        except OSError as err:
            raise ConfigError(f"{path}: cannot read {what}: {err.strerror}") from err
        source = str(path)
    try:
        return tomllib.loads(text), source
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{source}: not valid TOML: {err}") from err
