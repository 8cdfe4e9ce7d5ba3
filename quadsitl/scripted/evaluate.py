"""Judge a flown mission: each expectation against the telemetry the mission received."""

from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import Any

from quadsitl.scripted.engine import MissionClient, Series
from quadsitl.scripted.spec import Expectation


@dataclass(frozen=True)
class Verdict:
    expectation: Expectation
    passed: bool
    detail: str


def judge(exp: Expectation, client: MissionClient) -> Verdict:
    s = client.series[exp.what]
    if exp.deadline is None:
        return _every_sample(exp, s.t, s.v)
    start = window_start(exp, client)
    if isinstance(start, str):
        return Verdict(exp, False, start)
    return _becomes_true(exp, _from_start(s, start, exp.deadline), start)


def _from_start(s: Series, start: float, end: float) -> list[tuple[float, Any]]:
    """The samples that say what the quantity did from `start` to `end`: the last one at or before
    `start` (its value when the window opens; slow messages such as HEARTBEAT come once a second),
    then every later one up to `end`."""
    first = max(bisect.bisect_right(s.t, start) - 1, 0)
    return [(t, v) for t, v in zip(s.t[first:], s.v[first:]) if t <= end]


def window_start(exp: Expectation, client: MissionClient) -> float | str:
    """Where the window of a by / reaches_by expectation starts (mission time), or why it has none."""
    if exp.after is None:
        return exp.t_from if exp.t_from is not None else 0.0
    starts = client.action_starts
    if exp.after >= len(starts):
        return f"{exp.after_ref} never started"
    if starts[exp.after] > exp.deadline:
        return f"{exp.after_ref} started at {starts[exp.after]:.2f} s, after the deadline {exp.deadline:g} s"
    return starts[exp.after]


def _every_sample(exp: Expectation, ts, vs) -> Verdict:
    window = [(t, v) for t, v in zip(ts, vs) if exp.t_from <= t <= exp.t_to]
    if not window:
        return Verdict(exp, False, "no telemetry in the window")
    bad = [(t, v) for t, v in window if not exp.holds(v)]
    if bad:
        t, v = bad[0]
        return Verdict(exp, False, f"{len(bad)} of {len(window)} samples fail; first at t = {t:.2f} s: {_fmt(v)}")
    values = [v for _, v in window if isinstance(v, (int, float)) and not isinstance(v, bool)]
    span = f" ({min(values):.3g} … {max(values):.3g})" if values else ""
    return Verdict(exp, True, f"{len(window)} samples{span}")


def _becomes_true(exp: Expectation, window: list, start: float) -> Verdict:
    """`by`: a false sample then a true one in the window, and the last sample true;
    `reaches_by`: a false sample then a true one in the window."""
    deadline = exp.deadline
    if not window:
        return Verdict(exp, False, f"no telemetry from t = {start:.2f} s to {deadline:g} s")
    ok = [exp.holds(v) for _, v in window]
    rises = [window[k][0] for k in range(1, len(ok)) if ok[k] and not ok[k - 1]]
    t_last, v_last = window[-1]
    last = f"last sample t = {t_last:.2f} s: {_fmt(v_last)}"
    if rises and (exp.by is None or ok[-1]):
        # by: the last time it became true, after which it held to the deadline.
        t_rise = rises[0] if exp.by is None else rises[-1]
        held = "" if exp.by is None else f", still true at {deadline:g} s"
        return Verdict(exp, True, f"became true at {t_rise:.2f} s{held}")
    if rises:
        return Verdict(exp, False, f"became true at {rises[-1]:.2f} s but false at {deadline:g} s ({last})")
    if not any(ok):
        return Verdict(exp, False, f"never true from t = {start:.2f} s to {deadline:g} s ({last})")
    already = f"already true at the window's start t = {max(window[0][0], start):.2f} s"
    if all(ok):
        return Verdict(exp, False, f"{already} and never false by {deadline:g} s, so it never became true")
    t_false = window[ok.index(False)][0]
    return Verdict(exp, False, f"{already}, false from {t_false:.2f} s, never true again by "
                               f"{deadline:g} s ({last})")


def judge_all(client: MissionClient) -> list[Verdict]:
    return [judge(e, client) for e in client.mission.expectations]


def _fmt(v) -> str:
    return f"{v + 0.0:.3g}" if isinstance(v, float) else repr(v)  # + 0.0: -0 prints as 0


def table(verdicts: list[Verdict]) -> str:
    rows = [("result", "expectation", "detail")]
    for v in verdicts:
        rows.append(("PASS" if v.passed else "FAIL", v.expectation.describe()
                     + f"  ({v.expectation.location})", v.detail))
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    out = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    out.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(out)
