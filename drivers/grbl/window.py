"""The character-counting window: which lines sit unacknowledged in the controller's RX buffer.

Grbl answers every line with exactly one ``ok`` or ``error:N``, in order, so each response
belongs to the oldest unacknowledged line. The sender may keep lines in flight while the sum
of their bytes (newlines included) stays within the RX buffer (128 bytes on Grbl 1.1h,
1024 on grblHAL). Real-time bytes never enter the buffer and are not counted.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Generic, TypeVar

from cellctl.errors import GcodeError

T = TypeVar("T")


@dataclass(frozen=True)
class InFlight(Generic[T]):
    """A line in the controller's RX buffer or parser: the item and its size in bytes."""

    item: T
    size: int


class CharWindow(Generic[T]):
    """Character-counting window over an RX buffer of ``rx_size`` bytes."""

    def __init__(self, rx_size: int = 128) -> None:
        if rx_size < 2:
            raise ValueError(f"RX buffer size must be at least 2 bytes, got {rx_size}")
        self.rx_size = rx_size
        self._queue: deque[InFlight[T]] = deque()
        self._used = 0

    @property
    def used(self) -> int:
        """Bytes of unacknowledged lines, newlines included."""
        return self._used

    @property
    def free(self) -> int:
        return self.rx_size - self._used

    def __len__(self) -> int:
        return len(self._queue)

    def is_empty(self) -> bool:
        return not self._queue

    def fits(self, size: int) -> bool:
        """True when a line of ``size`` bytes may be sent now without overfilling the buffer."""
        return self._used + size <= self.rx_size

    def check_size(self, size: int, where: str = "line") -> None:
        """Raise :class:`GcodeError` when a line could never fit, not even in an empty buffer."""
        if size > self.rx_size:
            raise GcodeError(f"{where}: {size} bytes do not fit the controller's {self.rx_size}-byte RX buffer",
                             code=11)

    def push(self, item: T, size: int) -> None:
        """Record a line of ``size`` bytes as sent. The caller checks :meth:`fits` first."""
        self.check_size(size)
        if not self.fits(size):
            raise RuntimeError(f"window overfilled: {self._used} + {size} > {self.rx_size}")
        self._queue.append(InFlight(item, size))
        self._used += size

    def ack(self) -> T:
        """Match one ``ok``/``error`` to the oldest unacknowledged line and free its bytes.

        Raises :class:`LookupError` for a response with nothing in flight.
        """
        if not self._queue:
            raise LookupError("response with no line in flight")
        head = self._queue.popleft()
        self._used -= head.size
        return head.item

    def oldest(self) -> T | None:
        return self._queue[0].item if self._queue else None

    def items(self) -> list[T]:
        """The in-flight items, oldest first."""
        return [f.item for f in self._queue]

    def clear(self) -> list[T]:
        """Forget everything in flight (after a controller reset); returns what was dropped."""
        dropped = self.items()
        self._queue.clear()
        self._used = 0
        return dropped


__all__ = ["CharWindow", "InFlight"]
