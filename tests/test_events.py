"""The event queue the runner, the offline scenario and the Monte-Carlo share (core/events.py)."""

from quadsitl.core.events import EventQueue


def flown(actions: list[tuple[int, str]], start: int, stop: int) -> list:
    q, log = EventQueue(), []
    for tick, name in actions:
        q.at(tick, lambda n=name: log.append(n))
    q.fly(start, stop, lambda k0, k1: log.append((k0, k1)))
    return log


def test_segments_run_whole_between_due_ticks_in_scheduling_order():
    log = flown([(5, "b"), (0, "a"), (5, "c"), (10, "end")], 0, 10)
    assert log == ["a", (0, 5), "b", "c", (5, 10), "end"]


def test_no_events_is_one_segment_and_an_empty_horizon_none():
    assert flown([], 0, 200) == [(0, 200)]
    assert flown([(0, "a")], 0, 0) == ["a"]


def test_an_action_may_schedule_another_and_past_actions_run_at_once():
    q, log = EventQueue(), []
    q.at(3, lambda: (log.append("first"), q.at(4, lambda: log.append("second"))))
    q.at(-1, lambda: log.append("past"))
    q.fly(2, 6, lambda k0, k1: log.append((k0, k1)))
    assert log == ["past", (2, 3), "first", (3, 4), "second", (4, 6)]
    assert len(q) == 0 and q.next_tick() is None
