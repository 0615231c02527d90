"""The serial receive side of Grbl 1.1h: real-time bytes and the 128-byte RX ring.

As in ``serial.c``: the receive interrupt picks real-time commands off the
stream before they reach the buffer (they are never buffered and get no
``ok``), throws away unknown extended-ASCII bytes, and writes everything else
into the ring unless it is full, in which case the byte is silently dropped.
"""

from __future__ import annotations

from collections import deque

CMD_RESET = 0x18
CMD_STATUS_REPORT = ord("?")
CMD_CYCLE_START = ord("~")
CMD_FEED_HOLD = ord("!")
CMD_SAFETY_DOOR = 0x84
CMD_JOG_CANCEL = 0x85
CMD_FEED_OVR_RESET = 0x90
CMD_FEED_OVR_COARSE_PLUS = 0x91
CMD_FEED_OVR_COARSE_MINUS = 0x92
CMD_FEED_OVR_FINE_PLUS = 0x93
CMD_FEED_OVR_FINE_MINUS = 0x94
CMD_RAPID_OVR_RESET = 0x95
CMD_RAPID_OVR_MEDIUM = 0x96
CMD_RAPID_OVR_LOW = 0x97
CMD_SPINDLE_OVR_RESET = 0x99
CMD_SPINDLE_OVR_COARSE_PLUS = 0x9A
CMD_SPINDLE_OVR_COARSE_MINUS = 0x9B
CMD_SPINDLE_OVR_FINE_PLUS = 0x9C
CMD_SPINDLE_OVR_FINE_MINUS = 0x9D
CMD_SPINDLE_OVR_STOP = 0x9E
CMD_COOLANT_FLOOD_OVR_TOGGLE = 0xA0
CMD_COOLANT_MIST_OVR_TOGGLE = 0xA1

#: every byte the receive interrupt acts on without buffering
REALTIME = frozenset({
    CMD_RESET, CMD_STATUS_REPORT, CMD_CYCLE_START, CMD_FEED_HOLD, CMD_SAFETY_DOOR, CMD_JOG_CANCEL,
    CMD_FEED_OVR_RESET, CMD_FEED_OVR_COARSE_PLUS, CMD_FEED_OVR_COARSE_MINUS, CMD_FEED_OVR_FINE_PLUS,
    CMD_FEED_OVR_FINE_MINUS, CMD_RAPID_OVR_RESET, CMD_RAPID_OVR_MEDIUM, CMD_RAPID_OVR_LOW,
    CMD_SPINDLE_OVR_RESET, CMD_SPINDLE_OVR_COARSE_PLUS, CMD_SPINDLE_OVR_COARSE_MINUS,
    CMD_SPINDLE_OVR_FINE_PLUS, CMD_SPINDLE_OVR_FINE_MINUS, CMD_SPINDLE_OVR_STOP,
    CMD_COOLANT_FLOOD_OVR_TOGGLE, CMD_COOLANT_MIST_OVR_TOGGLE,
})


def classify(byte: int) -> str:
    """'realtime' (acted on at once), 'discard' (unknown byte > 0x7F) or 'buffer'."""
    if byte in REALTIME:
        return "realtime"
    if byte > 0x7F:
        return "discard"
    return "buffer"


class RxRing:
    """The firmware's serial read buffer: ``size`` usable bytes, overflow silently dropped."""

    def __init__(self, size: int = 128) -> None:
        self.size = size
        self._buf: deque[int] = deque()
        #: bytes lost because the ring was full (the firmware keeps no such count; for tests)
        self.dropped = 0

    def put(self, byte: int) -> bool:
        """Store one byte; False (and the byte is lost) when the ring is full."""
        if len(self._buf) >= self.size:
            self.dropped += 1
            return False
        self._buf.append(byte)
        return True

    def get(self) -> int | None:
        """The oldest byte, or None when empty (SERIAL_NO_DATA)."""
        return self._buf.popleft() if self._buf else None

    def clear(self) -> None:
        """``serial_reset_read_buffer``: what a soft reset does to unread input."""
        self._buf.clear()

    def available(self) -> int:
        """Free bytes, as ``serial_get_rx_buffer_available`` (the ``Bf:`` second field)."""
        return self.size - len(self._buf)

    def __len__(self) -> int:
        return len(self._buf)
