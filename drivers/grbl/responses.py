"""Classify the lines Grbl 1.1 sends back (interface.md "Message Summary").

Pure: a decoded line in, a frozen :class:`Response` out. Real-time command bytes live here too.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import Enum


class Kind(str, Enum):
    OK = "ok"
    ERROR = "error"          # error:N
    ALARM = "alarm"          # ALARM:N
    STATUS = "status"        # <...>
    BANNER = "banner"        # Grbl 1.1h ['$' for help]
    MSG = "msg"              # [MSG:...]
    GC = "gc"                # [GC:...]   ($G)
    VER = "ver"              # [VER:...]  ($I)
    OPT = "opt"              # [OPT:...]  ($I)
    PARAM = "param"          # [G54:...] .. [G92:], [TLO:], [PRB:]  ($#, probing)
    HELP = "help"            # [HLP:...]
    ECHO = "echo"            # [echo:...]
    SETTING = "setting"      # $x=val, $Nx=line
    STARTUP = "startup"      # >G54G20:ok
    OTHER = "other"


@dataclass(frozen=True)
class Response:
    """One line from the controller: its kind, numeric code (error/alarm) and payload text."""

    kind: Kind
    raw: str
    code: int | None = None
    text: str = ""          # payload: message body, status body, version string, ...
    name: str = ""          # PARAM: "G54", "PRB", ...; SETTING: "$110"

    @property
    def is_ack(self) -> bool:
        """True for the responses that acknowledge one sent line (``ok`` / ``error:N``)."""
        return self.kind in (Kind.OK, Kind.ERROR)


_BANNER = re.compile(r"^Grbl\s+(\S+)\s*\[.*\]\s*$")
_PARAM_NAMES = {"G54", "G55", "G56", "G57", "G58", "G59", "G28", "G30", "G92", "TLO", "PRB"}


def parse_response(line: str) -> Response:
    """Classify one line (CR/LF already stripped) received from a Grbl 1.1 controller."""
    s = line.strip()
    if s == "ok":
        return Response(Kind.OK, s)
    if s.startswith("error:"):
        return Response(Kind.ERROR, s, code=_int(s[6:]), text=s[6:])
    if s.startswith("ALARM:"):
        return Response(Kind.ALARM, s, code=_int(s[6:]), text=s[6:])
    if s.startswith("<") and s.endswith(">"):
        return Response(Kind.STATUS, s, text=s[1:-1])
    m = _BANNER.match(s)
    if m:
        return Response(Kind.BANNER, s, text=m.group(1))
    if s.startswith("[") and s.endswith("]"):
        body = s[1:-1]
        head, _, rest = body.partition(":")
        kinds = {"MSG": Kind.MSG, "GC": Kind.GC, "VER": Kind.VER, "OPT": Kind.OPT, "HLP": Kind.HELP,
                 "echo": Kind.ECHO}
        if head in kinds:
            return Response(kinds[head], s, text=rest)
        if head in _PARAM_NAMES:
            return Response(Kind.PARAM, s, text=rest, name=head)
        return Response(Kind.OTHER, s, text=body)
    if s.startswith("$") and "=" in s:
        name, _, value = s.partition("=")
        return Response(Kind.SETTING, s, text=value, name=name)
    if s.startswith(">"):
        body, _, result = s[1:].rpartition(":")
        code = None
        if body.endswith(":error"):  # ">G54G20:error:X"
            body = body[: -len(":error")]
            code = _int(result)
        return Response(Kind.STARTUP, s, code=code, text=body)
    return Response(Kind.OTHER, s, text=s)


def _int(text: str) -> int | None:
    try:
        return int(text.strip())
    except ValueError:
        return None


class RT:
    """Grbl 1.1 real-time command bytes (realtime_cmds.md): never buffered, never acknowledged."""

    STATUS = b"?"
    HOLD = b"!"
    RESUME = b"~"
    RESET = b"\x18"
    DOOR = b"\x84"
    JOG_CANCEL = b"\x85"
    FEED_100 = b"\x90"
    FEED_PLUS_10 = b"\x91"
    FEED_MINUS_10 = b"\x92"
    FEED_PLUS_1 = b"\x93"
    FEED_MINUS_1 = b"\x94"
    RAPID_100 = b"\x95"
    RAPID_50 = b"\x96"
    RAPID_25 = b"\x97"
    SPINDLE_100 = b"\x99"
    SPINDLE_PLUS_10 = b"\x9a"
    SPINDLE_MINUS_10 = b"\x9b"
    SPINDLE_PLUS_1 = b"\x9c"
    SPINDLE_MINUS_1 = b"\x9d"
    SPINDLE_STOP = b"\x9e"
    FLOOD_TOGGLE = b"\xa0"
    MIST_TOGGLE = b"\xa1"


def override_bytes(kind: str, current: int, target: int) -> bytes:
    """Real-time bytes that move an override from ``current`` to ``target`` percent.

    ``kind`` is ``"feed"`` (10..200 %), ``"spindle"`` (10..200 %) or ``"rapid"`` (25, 50, 100 %).
    Feed and spindle go to 100 % with one byte, then in steps of 10 and 1.
    """
    if kind == "rapid":
        table = {100: RT.RAPID_100, 50: RT.RAPID_50, 25: RT.RAPID_25}
        if target not in table:
            raise ValueError(f"rapid override must be 25, 50 or 100 %, got {target}")
        return table[target]
    if kind not in ("feed", "spindle"):
        raise ValueError(f"unknown override {kind!r} (feed, rapid, spindle)")
    if not 10 <= target <= 200:
        raise ValueError(f"{kind} override must be 10..200 %, got {target}")
    f = kind == "feed"
    reset, p10, m10, p1, m1 = ((RT.FEED_100, RT.FEED_PLUS_10, RT.FEED_MINUS_10, RT.FEED_PLUS_1, RT.FEED_MINUS_1)
                               if f else (RT.SPINDLE_100, RT.SPINDLE_PLUS_10, RT.SPINDLE_MINUS_10,
                                          RT.SPINDLE_PLUS_1, RT.SPINDLE_MINUS_1))
    out = b""
    value = current
    if abs(target - 100) < abs(target - current):
        out += reset
        value = 100
    delta = target - value
    tens, ones = divmod(abs(delta), 10)
    out += (p10 if delta > 0 else m10) * tens + (p1 if delta > 0 else m1) * ones
    return out


__all__ = ["Kind", "Response", "parse_response", "RT", "override_bytes"]
