"""A short `bin/soak`: exact stream counts, every setpoint accepted, memory flat after warm-up."""

from __future__ import annotations

import io

import pytest

from tools.soak import GOAL_PCT, report, report_udp, soak, soak_udp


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


@pytest.mark.network
def test_short_udp_soak_of_the_real_process():
    """`bin/soak --udp` for 90 simulated seconds: every message the process sent reached the client."""
    r = soak_udp(90.0)
    out = io.StringIO()
    report_udp(r, out)
    assert r["stream_mismatches"] == {}, out.getvalue()
    assert r["sent_by_simulator"] == r["received_total"] > 15_000
    assert r["received"]["ATTITUDE"] == 50 * 90 + 1
