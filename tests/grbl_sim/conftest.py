"""Fixtures for the Grbl simulator tests: a started simulator and a pyserial client on its pty."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest

from simulators.grbl import GrblSimulator
from simulators.grbl.testing import GrblClient, running_simulator


@pytest.fixture
def grbl_sim() -> Iterator[Callable[..., GrblSimulator]]:
    """Factory: ``grbl_sim(time_scale=20, ...)`` starts a simulator (stopped after the test)."""
    stack: list[Any] = []

    def make(**config: Any) -> GrblSimulator:
        cm = running_simulator(**config)
        sim = cm.__enter__()
        stack.append(cm)
        return sim

    yield make
    errors = []
    for cm in reversed(stack):
        try:
            cm.__exit__(None, None, None)
        except RuntimeError as err:
            errors.append(err)
    if errors:
        raise errors[0]


@pytest.fixture
def connect() -> Iterator[Callable[..., GrblClient]]:
    """Factory: ``connect(sim)`` opens the slave pty with pyserial (soft reset, banner read)."""
    clients: list[GrblClient] = []

    def make(sim: GrblSimulator, **kw: Any) -> GrblClient:
        c = GrblClient(sim.path, **kw)
        clients.append(c)
        return c

    yield make
    for c in clients:
        try:
            c.close()
        except Exception:
            pass


def stream_char_counting(client: GrblClient, lines: list[str], rx_size: int = 128,
                         timeout: float = 60.0) -> list[str]:
    """A character-counting sender (the Grbl wiki's algorithm): returns one response per line."""
    import time

    sent: list[int] = []
    responses: list[str] = []
    i = 0
    deadline = time.monotonic() + timeout
    while len(responses) < len(lines):
        while i < len(lines) and sum(sent) + len(lines[i]) + 1 <= rx_size:
            client.write(lines[i] + "\n")
            sent.append(len(lines[i]) + 1)
            i += 1
        line = client.readline(max(0.0, deadline - time.monotonic()))
        if line is None:
            raise AssertionError(f"stream stalled after {len(responses)} responses")
        if line == "ok" or line.startswith("error:"):
            responses.append(line)
            sent.pop(0)
    return responses


@pytest.fixture
def stream() -> Callable[..., list[str]]:
    """The character-counting sender above, as a fixture (test modules cannot import conftest)."""
    return stream_char_counting
