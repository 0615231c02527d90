"""Override arithmetic of Grbl 1.1h (``protocol_exec_rt_system``), as a pure function.

Feed 10-200 % (reset, +-10, +-1), rapid 100/50/25 %, spindle 10-200 %. The
firmware keeps one flag bit per command, so the same command twice in one pass
counts once; within a pass, resets apply before increments and, for rapids,
the lowest setting wins.
"""

from __future__ import annotations

from collections.abc import Iterable

from simulators.grbl import rx

FEED_RANGE = (10, 200)
SPINDLE_RANGE = (10, 200)

_FEED_STEP = {rx.CMD_FEED_OVR_COARSE_PLUS: 10, rx.CMD_FEED_OVR_COARSE_MINUS: -10,
              rx.CMD_FEED_OVR_FINE_PLUS: 1, rx.CMD_FEED_OVR_FINE_MINUS: -1}
_SPINDLE_STEP = {rx.CMD_SPINDLE_OVR_COARSE_PLUS: 10, rx.CMD_SPINDLE_OVR_COARSE_MINUS: -10,
                 rx.CMD_SPINDLE_OVR_FINE_PLUS: 1, rx.CMD_SPINDLE_OVR_FINE_MINUS: -1}


def apply_overrides(cmds: Iterable[int], feed: int, rapid: int, spindle: int) -> tuple[int, int, int]:
    """New (feed %, rapid %, spindle %) after one pass with the override bytes ``cmds`` pending."""
    pending = set(cmds)
    if rx.CMD_FEED_OVR_RESET in pending:
        feed = 100
    feed += sum(step for c, step in _FEED_STEP.items() if c in pending)
    if rx.CMD_RAPID_OVR_RESET in pending:
        rapid = 100
    if rx.CMD_RAPID_OVR_MEDIUM in pending:
        rapid = 50
    if rx.CMD_RAPID_OVR_LOW in pending:
        rapid = 25
    if rx.CMD_SPINDLE_OVR_RESET in pending:
        spindle = 100
    spindle += sum(step for c, step in _SPINDLE_STEP.items() if c in pending)
    feed = max(FEED_RANGE[0], min(FEED_RANGE[1], feed))
    spindle = max(SPINDLE_RANGE[0], min(SPINDLE_RANGE[1], spindle))
    return feed, rapid, spindle
