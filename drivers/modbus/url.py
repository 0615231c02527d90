"""Modbus link addresses: ``tcp://HOST:PORT`` and ``rtu://PATH?baud=19200&parity=N&id=1``."""

from __future__ import annotations

from dataclasses import dataclass
from urllib.parse import parse_qs, urlsplit

from cellctl.errors import ConfigError


@dataclass(frozen=True)
class LinkSpec:
    """Where a Modbus device is. ``timeout`` s per request; ``device_id`` None = the register map's."""

    kind: str                   # "tcp" | "rtu"
    host: str = ""
    port: int = 502
    path: str = ""
    baud: int = 19200
    parity: str = "N"
    device_id: int | None = None
    timeout: float = 0.5

    def __str__(self) -> str:
        if self.kind == "tcp":
            return f"tcp://{self.host}:{self.port}"
        return f"rtu://{self.path}?baud={self.baud}&parity={self.parity}"


def parse_link_url(url: str) -> LinkSpec:
    """Parse a Modbus link URL; ConfigError naming the URL when it is malformed."""
    parts = urlsplit(url)
    query = {k: v[-1] for k, v in parse_qs(parts.query, keep_blank_values=True).items()}
    unknown = set(query) - {"baud", "parity", "id", "timeout"}
    if unknown:
        raise ConfigError(f"{url}: unknown parameter(s) {', '.join(sorted(unknown))} (baud, parity, id, timeout)")
    try:
        dev = int(query["id"]) if "id" in query else None
        timeout = float(query.get("timeout", 0.5))
        baud = int(query.get("baud", 19200))
    except ValueError as err:
        raise ConfigError(f"{url}: bad parameter value: {err}") from err
    if dev is not None and not 1 <= dev <= 247:
        raise ConfigError(f"{url}: device id must be 1..247, got {dev}")
    if timeout <= 0 or baud <= 0:
        raise ConfigError(f"{url}: timeout and baud must be positive")
    parity = query.get("parity", "N").upper()
    if parity not in ("N", "E", "O"):
        raise ConfigError(f"{url}: parity must be N, E or O, got {parity!r}")
    if parts.scheme == "tcp":
        try:
            port = parts.port or 502
        except ValueError as err:
            raise ConfigError(f"{url}: bad port") from err
        if not parts.hostname:
            raise ConfigError(f"{url}: no host (expected tcp://HOST:PORT)")
        return LinkSpec("tcp", host=parts.hostname, port=port, device_id=dev, timeout=timeout)
    if parts.scheme == "rtu":
        path = (parts.netloc + parts.path) if parts.netloc else parts.path
        if not path:
            raise ConfigError(f"{url}: no port path (expected rtu:///dev/ttyUSB0?baud=19200)")
        return LinkSpec("rtu", path=path, baud=baud, parity=parity, device_id=dev, timeout=timeout)
    raise ConfigError(f"{url}: scheme must be tcp:// or rtu://")
