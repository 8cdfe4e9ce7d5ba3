"""Wall-clock pacing of the simulated clock: absolute deadlines, a speed factor, overrun counting.

Tick k is due at `start + k·dt/speed` of the monotonic clock, so the rate never drifts: a late tick
is followed by earlier sleeps until the schedule is met again. A tick that starts more than one
period late is an overrun; it is counted (and reported by the server), never hidden. After a stall
longer than `max_catch_up_s` the schedule is re-anchored instead of running a burst of ticks, and that
counts as a slip. `--speed max` has no deadlines: ticks run back to back.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field


LATENESS_BIN_S = 50e-6  # resolution of the tick-lateness histogram
LATENESS_BINS = 2000  # up to 100 ms; later ticks share the last bin


@dataclass
class PacerStats:
    overruns: int = 0  # ticks started more than one period late
    slips: int = 0  # re-anchorings after a stall
    worst_lateness_s: float = 0.0
    # ticks by how late they started (after the wait for their deadline), in LATENESS_BIN_S bins
    lateness: list[int] = field(default_factory=lambda: [0] * LATENESS_BINS)

    def median_lateness_s(self) -> float | None:
        """The median lateness of the ticks started so far (to the bin's middle), None if none."""
        total = sum(self.lateness)
        if not total:
            return None
        seen = 0
        for k, count in enumerate(self.lateness):
            seen += count
            if 2 * seen >= total:
                return (k + 0.5) * LATENESS_BIN_S
        return None  # pragma: no cover


class Pacer:
    def __init__(self, dt: float, speed: float, now: Callable[[], float],
                 max_catch_up_s: float = 0.25) -> None:
        if not (speed > 0):
            raise ValueError("speed must be > 0 (or inf for as fast as possible)")
        self.dt = dt
        self.speed = speed
        self.now = now
        self.period = 0.0 if math.isinf(speed) else dt / speed
        self.max_catch_up_s = max_catch_up_s
        self.stats = PacerStats()
        self._start = now()
        self._k = 0
        self._deadline = self._start

    def delay(self) -> float:
        """Seconds to wait before the next tick (0: run it now). Call once per tick, then tick."""
        if self.period == 0.0:
            return 0.0
        now = self.now()
        deadline = self._start + self._k * self.period
        late = now - deadline
        if late > self.period:
            self.stats.overruns += 1
            self.stats.worst_lateness_s = max(self.stats.worst_lateness_s, late)
            if late > self.max_catch_up_s:
                self.stats.slips += 1
                self._start += late  # re-anchor: simulated time falls behind the wall clock
                deadline = now
        self._k += 1
        self._deadline = deadline
        return max(0.0, deadline - now)

    def started(self) -> None:
        """The tick delay() was asked for starts now: count how late (the wait itself oversleeps)."""
        if self.period == 0.0:
            return
        late = max(0.0, self.now() - self._deadline)
        self.stats.lateness[min(int(late / LATENESS_BIN_S), LATENESS_BINS - 1)] += 1
