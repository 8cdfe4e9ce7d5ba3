"""A short `bin/soak`: exact stream counts, every setpoint accepted, memory flat after warm-up."""

from __future__ import annotations

import io

from quadsitl.sitl.soak import GOAL_PCT, report, soak


def test_short_soak_counts_exactly_and_holds_memory():
    r = soak(90.0, report_every_s=1e9)
    out = io.StringIO()
    report(r, out)
    assert r["stream_mismatches"] == {}, out.getvalue()
    assert r["received"]["ATTITUDE"] == 50 * 90 + 1
    assert r["setpoints_accepted"] == r["setpoints_sent"] == 50 * 90
    assert r["rejected_input"] == {"BAD_FRAME": 90}  # one garbage datagram a second, t = 1 … 90 s
    assert r["rss_growth_pct"] <= GOAL_PCT and r["ok"]
    assert "soak: OK" in out.getvalue()
