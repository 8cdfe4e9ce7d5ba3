"""The pacer: absolute deadlines, speed factor, overruns counted, slips after a stall."""

from __future__ import annotations

import math

import pytest

from quadsitl.runtime.clock import Pacer


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def run(pacer: Pacer, clock: FakeClock, ticks: int, work_s: float = 0.0) -> list[float]:
    starts = []
    for _ in range(ticks):
        clock.t += pacer.delay()
        starts.append(clock.t)
        clock.t += work_s
    return starts


@pytest.mark.parametrize("speed", [1.0, 10.0, 0.5])
def test_ticks_start_on_absolute_deadlines_without_drift(speed):
    clock = FakeClock()
    pacer = Pacer(0.01, speed, clock)
    starts = run(pacer, clock, 1000, work_s=0.3 * 0.01 / speed)
    assert starts[-1] - starts[0] == pytest.approx(999 * 0.01 / speed, abs=1e-9)
    assert pacer.stats.overruns == 0


def test_a_late_tick_is_counted_and_the_schedule_caught_up():
    clock = FakeClock()
    pacer = Pacer(0.01, 1.0, clock)
    run(pacer, clock, 10)
    clock.t += 0.05  # a 50 ms stall
    starts = run(pacer, clock, 20)
    assert pacer.stats.overruns >= 1 and pacer.stats.slips == 0
    assert starts[-1] == pytest.approx(100.0 + 29 * 0.01)  # back on the original schedule


def test_a_long_stall_reanchors_and_counts_a_slip():
    clock = FakeClock()
    pacer = Pacer(0.01, 1.0, clock)
    run(pacer, clock, 10)
    clock.t += 1.0
    starts = run(pacer, clock, 10)
    assert pacer.stats.slips == 1 and pacer.stats.worst_lateness_s > 0.9
    assert starts[-1] - starts[0] == pytest.approx(9 * 0.01)  # no burst of catch-up ticks


def test_speed_max_never_waits():
    clock = FakeClock()
    pacer = Pacer(0.01, math.inf, clock)
    assert all(pacer.delay() == 0.0 for _ in range(100)) and pacer.stats.overruns == 0
    with pytest.raises(ValueError):
        Pacer(0.01, 0.0, clock)


def test_median_lateness_counts_how_late_each_tick_started_after_its_wait():
    clock = FakeClock()
    pacer = Pacer(0.01, 1.0, clock)
    assert pacer.stats.median_lateness_s() is None
    oversleep = [0.0002] * 6 + [0.0031] * 3 + [0.5]  # the wait overshoots; one tick after a stall
    for extra in oversleep:
        clock.t += pacer.delay() + extra
        pacer.started()
        clock.t += 0.001
    median = pacer.stats.median_lateness_s()
    assert 0.0002 <= median <= 0.0002 + 50e-6
    assert sum(pacer.stats.lateness) == len(oversleep) and pacer.stats.lateness[-1] == 1


def test_speed_max_records_no_lateness():
    pacer = Pacer(0.01, math.inf, FakeClock())
    pacer.delay()
    pacer.started()
    assert pacer.stats.median_lateness_s() is None
