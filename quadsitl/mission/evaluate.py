"""Judge a flown mission: each expectation against the telemetry the mission received."""

from __future__ import annotations

from dataclasses import dataclass

from quadsitl.mission.engine import MissionClient
from quadsitl.mission.spec import Expectation


@dataclass(frozen=True)
class Verdict:
    expectation: Expectation
    passed: bool
    detail: str


def judge(exp: Expectation, client: MissionClient) -> Verdict:
    s = client.series[exp.what]
    if exp.by is not None:
        for t, v in zip(s.t, s.v):
            if t > exp.by:
                break
            if exp.holds(v):
                return Verdict(exp, True, f"true at t = {t:.2f} s")
        last = next((v for t, v in zip(reversed(s.t), reversed(s.v)) if t <= exp.by), None)
        return Verdict(exp, False, f"never true by {exp.by:g} s (last value {_fmt(last)})")
    window = [(t, v) for t, v in zip(s.t, s.v) if exp.t_from <= t <= exp.t_to]
    if not window:
        return Verdict(exp, False, "no telemetry in the window")
    bad = [(t, v) for t, v in window if not exp.holds(v)]
    if bad:
        t, v = bad[0]
        return Verdict(exp, False, f"{len(bad)} of {len(window)} samples fail; first at t = {t:.2f} s: {_fmt(v)}")
    values = [v for _, v in window if isinstance(v, (int, float)) and not isinstance(v, bool)]
    span = f" ({min(values):.3g} … {max(values):.3g})" if values else ""
    return Verdict(exp, True, f"{len(window)} samples{span}")


def judge_all(client: MissionClient) -> list[Verdict]:
    return [judge(e, client) for e in client.mission.expectations]


def _fmt(v) -> str:
    return f"{v:.3g}" if isinstance(v, float) else repr(v)


def table(verdicts: list[Verdict]) -> str:
    rows = [("result", "expectation", "detail")]
    for v in verdicts:
        rows.append(("PASS" if v.passed else "FAIL", v.expectation.describe()
                     + f"  (line {v.expectation.line})", v.detail))
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    out = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    out.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(out)
