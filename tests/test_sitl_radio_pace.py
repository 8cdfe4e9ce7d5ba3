"""Stream throttling on RADIO_STATUS (autopilot/radio_pace.py): each personality slows its streams
on a link whose radio reports its buffer low, and speeds them up again when it has room."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from test_sitl_core import make
from test_sitl_links import radio


def rate(c, net, msg_type: str, seconds: float = 2.0) -> float:
    """Messages of msg_type per second the client receives over the next seconds."""
    c.take()
    net.run(seconds)
    return len(c.take(msg_type)) / seconds


def reports(c, net, txbuf: int, n: int) -> None:
    """n RADIO_STATUS from the link's radio (SiK: system 51, component 68), one a second."""
    for _ in range(n):
        c.send(M.MAVLink_radio_status_message(200, 200, txbuf, 40, 40, 0, 0))
        net.run(1.0)


def slowed_and_recovered(personality: str, low: int, low_n: int, high_n: int):
    """(ATTITUDE Hz at the start, after low_n reports of txbuf `low`, after high_n more of 100)."""
    sim, net, c = make(personality)
    radio_status = net.peer(1, port=50001, sysid=51, compid=68)
    before = rate(c, net, "ATTITUDE")
    reports(radio_status, net, low, low_n)
    slowed = rate(c, net, "ATTITUDE")
    reports(radio_status, net, 100, high_n)
    return before, slowed, rate(c, net, "ATTITUDE"), sim


def test_px4_multiplies_its_rates_by_0_8_per_critical_report_and_recovers_by_2_5_percent():
    before, slowed, after, sim = slowed_and_recovered("px4", 10, 5, 46)
    assert before == pytest.approx(50, abs=1)
    assert slowed == pytest.approx(50 * 0.8 ** 5, abs=1.5)  # 16.4 Hz
    assert after == pytest.approx(50, abs=1)  # 0.8^5 · 1.025^46 ≥ 1


def test_ardupilot_adds_60_ms_per_critical_report_and_takes_it_back():
    before, slowed, after, sim = slowed_and_recovered("ardupilot", 10, 5, 14)
    assert before == pytest.approx(50, abs=1)
    assert slowed == pytest.approx(1 / (0.020 + 0.300), abs=0.6)  # 20 ms + 5 · 60 ms
    assert after == pytest.approx(50, abs=1)
    assert sim.stream_groups[0].pace.slowdown_ms == 0


@pytest.mark.parametrize("personality, txbuf, slows", [
    ("px4", 30, True), ("px4", 40, False),  # 25..35: 2.5 % a report; 35..50: no change
    ("ardupilot", 40, True), ("ardupilot", 70, False)])  # < 50: 20 ms a report; 50..90: no change
def test_only_a_buffer_below_the_threshold_slows_the_streams(personality, txbuf, slows):
    before, slowed, _, _ = slowed_and_recovered(personality, txbuf, 8, 0)
    assert (slowed < before - 1) is slows, (before, slowed)


def test_the_heartbeat_and_the_other_link_keep_their_rates():
    sim, net, c = make("ardupilot")
    gcs = net.peer(0, port=50002)
    gcs.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    reports(net.peer(1, port=50001, sysid=51, compid=68), net, 0, 10)
    assert rate(c, net, "ATTITUDE") < 2
    assert rate(c, net, "HEARTBEAT", 4.0) == pytest.approx(1, abs=0.25)
    assert rate(gcs, net, "ATTITUDE") == pytest.approx(50, abs=1)  # its radio said nothing


def test_a_capped_link_paces_itself_on_its_own_radio_reports():
    """The impaired link's radio tells the vehicle its queue is full: PX4 slows the link's streams
    until the queue is no longer full, and the overflow stops."""
    tr, lat, status = radio("down.rate=57600baud&down.queue=4096", 20)
    assert status[1].txbuf < 10 and tr.down.stats.overflow > 0  # full at first
    assert min(s.txbuf for s in status[-5:]) > 50  # room once paced
    assert max(lat[-100:]) < 0.2  # the queue no longer holds the telemetry back
    assert tr.runner.sim.stream_groups[1].pace.rate_mult < 0.6
