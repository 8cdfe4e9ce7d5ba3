"""The event queue every driver of simulated time shares: actions keyed by the tick they are due.

The SITL's runner (autopilot/runner.py) steps tick by tick and runs, before each tick, the actions
due at it (datagrams arriving, scheduled setpoints, parameter and failure events, delayed
deliveries). The offline scenario and the Monte-Carlo (scenario/runner.py, montecarlo/batch.py) have
no autopilot to run between ticks, so `fly` hands the compiled chain whole segments: from one due
tick to the next, in one call. Both run the actions of one tick in the order they were scheduled.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable


class EventQueue:
    """Actions due at ticks; among actions of one tick, first scheduled, first run."""

    def __init__(self) -> None:
        self._heap: list[tuple[int, int, Callable[[], None]]] = []
        self._order = itertools.count()

    def at(self, tick: int, action: Callable[[], None]) -> None:
        heapq.heappush(self._heap, (tick, next(self._order), action))

    def run_due(self, tick: int) -> None:
        """Run every action due at or before `tick` (an action may schedule more)."""
        while self._heap and self._heap[0][0] <= tick:
            heapq.heappop(self._heap)[2]()

    def next_tick(self) -> int | None:
        """The tick the earliest action is due at (None: nothing is scheduled)."""
        return self._heap[0][0] if self._heap else None

    def __len__(self) -> int:
        return len(self._heap)

    def fly(self, start: int, stop: int, segment: Callable[[int, int], None]) -> None:
        """From tick `start` to `stop`: the actions due, then `segment(k0, k1)` flies ticks k0..k1−1
        up to the next action's tick, and so on; actions due at `stop` run last (they set what the
        final row commands, after which nothing flies)."""
        k = start
        while True:
            self.run_due(k)
            due = self.next_tick()
            k1 = stop if due is None else min(max(due, k), stop)
            if k1 > k:
                segment(k, k1)
                k = k1
            if k >= stop:
                self.run_due(stop)
                return


__all__ = ["EventQueue"]
