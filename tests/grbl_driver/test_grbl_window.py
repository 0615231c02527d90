"""The character-counting window and the response matcher (no port)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from cellctl.errors import GcodeError
from drivers.grbl.window import CharWindow


def test_window_counts_bytes_and_matches_oldest() -> None:
    w: CharWindow[str] = CharWindow(10)
    w.push("a", 4)
    w.push("b", 5)
    assert w.used == 9 and not w.fits(2) and w.fits(1)
    assert w.ack() == "a" and w.used == 5
    assert w.ack() == "b" and w.is_empty()
    with pytest.raises(LookupError):
        w.ack()


def test_line_larger_than_empty_window_is_an_error() -> None:
    w: CharWindow[str] = CharWindow(128)
    with pytest.raises(GcodeError):
        w.check_size(129, "line 7")
    w.check_size(128)


@pytest.mark.parametrize("rx", [128, 1024])
def test_rx_size_configurable(rx: int) -> None:
    w: CharWindow[int] = CharWindow(rx)
    n = 0
    while w.fits(21):
        w.push(n, 21)
        n += 1
    assert n == rx // 21 and w.used <= rx


@given(st.lists(st.one_of(st.integers(1, 40), st.just(0)), max_size=200), st.integers(40, 300))
def test_window_never_overfills_and_acks_in_order(ops: list[int], rx: int) -> None:
    """Random sends (size) and acks (0): bytes in flight never exceed rx and acks come back FIFO."""
    w: CharWindow[int] = CharWindow(rx)
    sent: list[int] = []
    acked: list[int] = []
    for i, op in enumerate(ops):
        if op == 0:
            if not w.is_empty():
                acked.append(w.ack())
        elif w.fits(op):
            w.push(i, op)
            sent.append(i)
        assert 0 <= w.used <= rx
        assert w.used == sum(f.size for f in w._queue)
    acked += w.clear()
    assert acked == sent
