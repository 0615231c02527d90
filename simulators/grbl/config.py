"""Configuration of the GRBL simulator and its fault injection.

Line numbers ``K`` count the lines the controller received (1-based, every line
ending the firmware saw, a ``\\r\\n`` pair counted once), the same count the
executed-block log uses when a line has no ``N`` word. Byte offsets ``B``
count every byte received from the wire (0-based), real-time bytes included.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from cellctl.errors import ConfigError


@dataclass
class Faults:
    """Faults to inject; each fires once. Settable at run time on ``sim.faults``.

    - ``close_after_lines``: after answering line N, close the pty (the client sees EIO, the port vanishes).
    - ``reset_at_line``: when line K arrives, act as if 0x18 had been received instead.
    - ``error_at_line``: ``(K, N)`` answer line K with ``error:N`` and do not execute it.
    - ``drop_byte_at`` / ``garble_byte_at``: lose byte B, or flip bits ``garble_mask`` of it.
    - ``stall``: ``(K, T)`` when line K arrives, read nothing and answer nothing for T wall-clock
      seconds (motion goes on; the line is processed after the stall).
    - ``swallow_ok_at_line``: execute line K but send no ``ok`` for it.
    """

    close_after_lines: int | None = None
    reset_at_line: int | None = None
    error_at_line: tuple[int, int] | None = None
    drop_byte_at: int | None = None
    garble_byte_at: int | None = None
    garble_mask: int = 0x01
    stall: tuple[int, float] | None = None
    swallow_ok_at_line: int | None = None
    #: names of the faults that have fired, in order (for tests and logs)
    fired: list[str] = field(default_factory=list)

    def validate(self) -> None:
        """Raise ConfigError for a nonsensical fault (names the field)."""
        for name in ("close_after_lines", "reset_at_line", "swallow_ok_at_line"):
            v = getattr(self, name)
            if v is not None and v < 1:
                raise ConfigError(f"fault {name}: line number must be >= 1, got {v}")
        for name in ("drop_byte_at", "garble_byte_at"):
            v = getattr(self, name)
            if v is not None and v < 0:
                raise ConfigError(f"fault {name}: byte offset must be >= 0, got {v}")
        if self.error_at_line is not None:
            k, n = self.error_at_line
            if k < 1 or not 1 <= n <= 255:
                raise ConfigError(f"fault error_at_line: need line >= 1 and code 1..255, got {self.error_at_line}")
        if self.stall is not None and (self.stall[0] < 1 or self.stall[1] < 0):
            raise ConfigError(f"fault stall: need line >= 1 and seconds >= 0, got {self.stall}")
        if not 1 <= self.garble_mask <= 0xFF:
            raise ConfigError(f"fault garble_mask: must be 1..255, got {self.garble_mask}")


@dataclass
class SimConfig:
    """How the simulated controller runs. Times s, lengths mm.

    ``time_scale`` K: K simulated seconds pass per wall-clock second (motion, dwells,
    homing and, when ``baud`` is set, the wire all run K times faster).
    ``settings``: ``$n`` values applied over the factory defaults at power-up (like EEPROM).
    ``startup_lines``: ``$N0``/``$N1`` blocks run after power-up and each reset.
    ``power_on_position``: where the machine physically stands at power-up, in the machine
    coordinates homing establishes (mm); MPos reads 0 until ``$H``.
    ``line_time``: simulated seconds the firmware spends parsing one line (0 = instantaneous).
    ``keep_executed``: keep executed-block records in memory (``sim.executed``); a long run from the
    command line keeps only the JSONL file.
    ``eeprom_byte_time``: simulated seconds per EEPROM byte written by ``$n=``, ``$N``, ``$I=``,
    ``$RST``, G10 L2/L20, G28.1, G30.1 (0 = off; 0.0034 models an ATmega328p). While it writes,
    interrupts are off: the line's ``ok`` waits, and received bytes beyond the UART's 2-byte FIFO
    are lost, which is why senders must use send-response for those commands.
    """

    time_scale: float = 1.0
    baud: int | None = None
    executed_log: str | os.PathLike[str] | None = None
    settings: dict[int, float] = field(default_factory=dict)
    startup_lines: tuple[str, str] = ("", "")
    link: str | os.PathLike[str] | None = None
    rx_buffer: int = 128
    planner_blocks: int = 15
    power_on_position: tuple[float, float, float] = (-100.0, -100.0, -5.0)
    line_time: float = 0.0
    eeprom_byte_time: float = 0.0
    keep_executed: bool = True
    tick: float = 0.002
    faults: Faults = field(default_factory=Faults)

    def validate(self) -> None:
        if not self.time_scale > 0:
            raise ConfigError(f"time_scale must be > 0, got {self.time_scale}")
        if self.baud is not None and self.baud <= 0:
            raise ConfigError(f"baud must be > 0, got {self.baud}")
        if self.rx_buffer < 1 or self.planner_blocks < 1:
            raise ConfigError("rx_buffer and planner_blocks must be >= 1")
        if self.line_time < 0 or self.tick <= 0 or self.eeprom_byte_time < 0:
            raise ConfigError("line_time and eeprom_byte_time must be >= 0 and tick > 0")
        self.faults.validate()


def load_settings_file(path: str | os.PathLike[str]) -> dict[int, float]:
    """Read ``$n=value`` lines (blank lines and ``;``/``(`` comments allowed) into a dict.

    Raises ConfigError naming the file and line for anything else.
    """
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as err:
        raise ConfigError(f"{p}: cannot read settings file: {err.strerror}") from err
    from simulators.grbl.settings import GrblSettings

    out: dict[int, float] = {}
    where: dict[int, int] = {}
    for no, raw in enumerate(text.splitlines(), 1):
        line = raw.split(";", 1)[0].split("(", 1)[0].strip().replace(" ", "")
        if not line:
            continue
        if not line.startswith("$") or "=" not in line:
            raise ConfigError(f"{p}:{no}: expected a setting like $110=3000, got {raw.strip()!r}")
        key, _, val = line[1:].partition("=")
        try:
            out[int(key)] = float(val)
        except ValueError as err:
            raise ConfigError(f"{p}:{no}: bad setting {raw.strip()!r}") from err
        where[int(key)] = no
    scratch = GrblSettings()
    for n in sorted(out, key=lambda k: (k == 20, k)):  # EEPROM content: $20 needs $22, whatever the order
        code = scratch.store(n, out[n])
        if code:
            raise ConfigError(f"{p}:{where[n]}: ${n}={out[n]:g} rejected by the firmware with error:{code}")
    return out
