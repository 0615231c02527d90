"""A progress hook for long computations (flatten iterations, bundle-adjustment iterations).

A caller that wants to watch — the cell job's stage worker — installs a callback with
:func:`watch`; the computation calls :func:`report` at each step. Without a callback
:func:`report` costs one context-variable lookup, so the pure cores stay free of UI concerns.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Callable, Iterator
from typing import Any

Callback = Callable[[str, dict[str, Any]], None]
_CALLBACK: contextvars.ContextVar[Callback | None] = contextvars.ContextVar("cellctl_progress", default=None)


def report(kind: str, **data: Any) -> None:
    """Tell the watcher (if any) about one step: ``kind`` e.g. "flatten" or "ba", figures in ``data``."""
    cb = _CALLBACK.get()
    if cb is not None:
        cb(kind, data)


@contextlib.contextmanager
def watch(callback: Callback) -> Iterator[None]:
    """Route :func:`report` calls made inside the ``with`` block (this thread / context) to ``callback``."""
    token = _CALLBACK.set(callback)
    try:
        yield
    finally:
        _CALLBACK.reset(token)
