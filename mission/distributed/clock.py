"""Sim-time clocks: the one notion of time every brain, transport and network model uses.

A :class:`ManualClock` is advanced by its owner (the loopback run's loop, or an agent process
following the world's sim time); callbacks scheduled with :meth:`ManualClock.call_at` run in
(time, order of scheduling) order when the clock passes their time, so a run is deterministic.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable

from models.errors import RunError


class ManualClock:
    """Sim time in seconds, advanced explicitly; runs scheduled callbacks when their time comes."""

    def __init__(self, start: float = 0.0) -> None:
        self._now = float(start)
        self._queue: list[tuple[float, int, Callable[[], None]]] = []
        self._order = itertools.count()

    def now(self) -> float:
        """Current sim time, s."""
        return self._now

    def call_at(self, t: float, fn: Callable[[], None]) -> None:
        """Run ``fn`` when the clock reaches ``t`` s (at once, on the next advance, if ``t`` is past)."""
        heapq.heappush(self._queue, (max(float(t), self._now), next(self._order), fn))

    def next_time(self) -> float | None:
        """Time of the earliest scheduled callback, or None."""
        return self._queue[0][0] if self._queue else None

    def advance(self, t: float) -> int:
        """Move to ``t`` s, running every callback due by then (callbacks may schedule more).

        Returns how many ran. Time never goes back: ``t`` before now is an error.
        """
        t = float(t)
        if t < self._now:
            raise RunError(f"clock cannot go back from {self._now} s to {t} s")
        ran = 0
        while self._queue and self._queue[0][0] <= t:
            due, _, fn = heapq.heappop(self._queue)
            self._now = due
            fn()
            ran += 1
        self._now = t
        return ran
