"""Helpers for the motion tests: feeding a Planner in small simulated-time steps."""

from __future__ import annotations

import pytest

from cellctl.motion import Move, Planner


def _drive(planner: Planner, moves: list[Move], dt: float = 0.002, max_time: float = 1e5,
           on_step=None) -> tuple[float, list[Move]]:  # type: ignore[no-untyped-def]
    """Feed ``moves`` whenever a slot is free, advancing ``dt`` s each step; (sim time, completed)."""
    todo = list(moves)
    done: list[Move] = []
    t = 0.0
    while todo or not planner.is_empty():
        while todo and planner.free() > 0:
            planner.push(todo.pop(0))
        done += planner.advance(dt)
        t += dt
        if on_step is not None:
            on_step(planner, t)
        if t > max_time:
            raise AssertionError("planner did not finish")
    return t, done


@pytest.fixture()
def drive():  # type: ignore[no-untyped-def]
    """``drive(planner, moves, dt=0.002, max_time=1e5, on_step=None) -> (seconds, completed moves)``."""
    return _drive
