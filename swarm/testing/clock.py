"""An asyncio event loop whose clock is virtual: time advances only when nothing is ready
to run, straight to the next timer. Code under it (timeouts, emulated radio latency,
``call_later``) runs deterministically and as fast as the CPU allows; tests then assert
exact virtual times instead of wall-clock medians. Like Trio's ``MockClock`` with
``autojump_threshold=0``.

Only for code whose I/O is in memory: a real socket's readiness is polled without
waiting, so a loop with pending network I/O but no timer would spin.
"""

from __future__ import annotations

import asyncio
import selectors
from typing import Any


class _JumpingSelector(selectors.DefaultSelector):
    """Never blocks: when the loop would wait ``timeout`` seconds, the clock jumps."""

    def __init__(self, loop: VirtualClockLoop) -> None:
        super().__init__()
        self._vloop = loop

    def select(self, timeout: float | None = None) -> list[Any]:
        ready = super().select(0)
        if not ready and timeout is not None and timeout > 0:
            self._vloop.advance(timeout)
        return ready


class VirtualClockLoop(asyncio.SelectorEventLoop):
    """A selector event loop with a virtual ``time()`` starting at ``start``."""

    def __init__(self, start: float = 0.0) -> None:
        self._now = start
        super().__init__(_JumpingSelector(self))
        self._clock_resolution = 1e-12

    def time(self) -> float:
        return self._now

    def advance(self, seconds: float) -> None:
        """Move the clock forward (the loop does it by itself when idle)."""
        if seconds < 0:
            raise ValueError(f"time cannot go back ({seconds} s)")
        self._now += seconds
