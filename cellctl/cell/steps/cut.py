"""cut: placeholder until the machine layer lands (see the next commit)."""

from cellctl.errors import ConfigError


def run(ctx) -> dict:  # type: ignore[no-untyped-def]
    raise ConfigError("the cut stage is not built yet")
