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
from dataclasses import dataclass


@dataclass
class PacerStats:
    overruns: int = 0  # ticks started more than one period late
    slips: int = 0  # re-anchorings after a stall
    worst_lateness_s: float = 0.0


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
        return max(0.0, deadline - now)
