"""Bad links on purpose (autopilot/impair.py): measured on simulated time, through the one runner."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.mavlink.endpoints import EndpointError, parse_url
from quadsitl.mavlink.impairment import Direction, ImpairmentError, parse
from quadsitl.mavlink.protocol import Link
from quadsitl.autopilot.loopback import Loopback
from quadsitl.autopilot.runner import Callback, Runner
from quadsitl.autopilot.simulator import SimOptions, Simulator
from quadsitl.scripted import builtin
from quadsitl.scripted.deterministic import fly_deterministic
from test_sitl_core import make, set_param

CLIENT = ("127.0.0.1", 50000)
Z99 = 2.5758  # two-sided 99 % quantile of the normal


def within_binomial(k: int, n: int, p: float) -> bool:
    """k successes of n are within the 99 % band of a binomial(n, p) (normal approximation)."""
    return abs(k - n * p) <= Z99 * math.sqrt(n * p * (1 - p))


# --- the URL grammar ------------------------------------------------------------------------------
def test_url_sets_both_directions_or_each():
    ep = parse_url("udpin:127.0.0.1:14540?loss=5%&delay=80ms&jitter=20ms&seed=3")
    assert ep.bind == ("127.0.0.1", 14540) and ep.name == "udpin:127.0.0.1:14540"
    imp = ep.impairment
    assert imp.seed == 3 and imp.up == imp.down == Direction(loss=0.05, delay_s=0.08, jitter_s=0.02)
    imp = parse("up.loss=0.2&down.delay=0.1s&down.rate=57600baud&down.queue=2048&dup=1%")
    assert imp.up == Direction(loss=0.2, dup=0.01)
    assert imp.down == Direction(delay_s=0.1, rate=5760.0, queue=2048, dup=0.01)
    assert parse_url("udpin:127.0.0.1:14540").impairment is None


@pytest.mark.parametrize("query, words", [
    ("loss=150%", "at most 100%"), ("delay=-3ms", "≥ 0"), ("lost=5%", "unknown link setting"),
    ("loss", "key=value"), ("up.queue=1.5", "whole number"), ("seed=x", "a number"),
])
def test_bad_settings_are_refused_with_the_reason(query, words):
    with pytest.raises(EndpointError, match=words):
        parse_url("udpin:127.0.0.1:14540?" + query)


# --- loss ------------------------------------------------------------------------------------------
def test_binomial_checker_refuses_a_share_off_by_five_points():
    assert within_binomial(2400, 3000, 0.8)
    assert not within_binomial(2250, 3000, 0.8)  # 75 %: must fail


def ping_replies(query: str, seconds: float = 60.0, seed: int = 0) -> tuple[int, int]:
    """A 50 Hz PING stream from a client over an impaired API link: (sent, answered)."""
    sim, net, c = make()
    net.runner.impair(1, query + f"&seed={seed}")
    n = round(seconds * 50)
    for k in range(n):
        c.send(M.MAVLink_ping_message(k, k, 0, 0))
        net.run(0.02)
    net.run(0.5)
    return n, len(c.take("PING"))


@pytest.mark.parametrize("query", ["up.loss=20%", "down.loss=20%"])
def test_a_50_hz_stream_under_20_percent_loss_delivers_80_percent(query):
    n, got = ping_replies(query)
    assert within_binomial(got, n, 0.8), (got, n)


def test_the_same_seed_loses_the_same_datagrams_and_another_seed_others():
    assert ping_replies("loss=10%", 5, seed=1) == ping_replies("loss=10%", 5, seed=1)
    assert ping_replies("loss=10%", 5, seed=1) != ping_replies("loss=10%", 5, seed=2)


def lost_runs(query: str, n: int = 5000) -> list[int]:
    """Lengths of the runs of consecutive lost datagrams of n sent up the link."""
    sim, net, c = make()
    tr = net.runner.impair(1, query)
    runs, run = [], 0
    for _ in range(n):
        before = tr.up.stats.datagrams - tr.up.stats.lost - tr.up.stats.burst_lost
        tr.inbound(sim.t, 10)
        delivered = tr.up.stats.datagrams - tr.up.stats.lost - tr.up.stats.burst_lost > before
        if delivered and run:
            runs.append(run)
        run = 0 if delivered else run + 1
    return runs


def test_gilbert_elliott_loses_in_bursts_of_the_mean_length():
    # good → bad 2 %, bad → good 20 %: a bad spell lasts 1/0.2 = 5 datagrams on average, 1/11 of the time
    runs = lost_runs("up.ge_p=2%&up.ge_r=20%")
    assert 4.0 < sum(runs) / len(runs) < 6.0
    assert 0.06 < sum(runs) / 5000 < 0.12
    independent = lost_runs("up.loss=9%")  # the same share, independent: runs of about 1.1
    assert sum(independent) / len(independent) < 1.3


# --- delay, duplication, reordering ---------------------------------------------------------------
def timesync_round_trip(query: str, rate_hz: float = 100.0) -> float:
    """Seconds from a TIMESYNC request leaving the client to the answer reaching it."""
    sim = Simulator(SimOptions(rate_hz=rate_hz), [Link("api")])
    got = []
    mav = M.MAVLink(None, 255, 190)
    runner = Runner(sim, [Callback(lambda data, addr: got.extend(
        (sim.t, m) for m in mav.parse_buffer(data) or [] if m.get_type() == "TIMESYNC"))])
    runner.impair(0, query)
    runner.run(0.5)
    sent = sim.t
    runner.receive(0, M.MAVLink_timesync_message(0, round(sent * 1e9)).pack(mav), CLIENT)
    runner.run(1.0, until=lambda: bool(got))
    t, reply = got[0]
    assert reply.ts1 == round(sent * 1e9)
    return t - sent


def test_a_timesync_round_trip_through_100_ms_each_way_reads_200_ms_within_a_tick():
    assert abs(timesync_round_trip("delay=100ms") - 0.2) <= 0.01 + 1e-9
    assert abs(timesync_round_trip("delay=100ms", rate_hz=250) - 0.2) <= 0.004 + 1e-9
    assert abs(timesync_round_trip("up.delay=100ms") - 0.2) > 0.01  # must fail: one way only


def test_jitter_spreads_arrivals_without_reordering_and_reorder_does():
    sim, net, c = make()
    tr = net.runner.impair(1, "up.delay=50ms&up.jitter=40ms")
    times = [tr.inbound(k * 0.02, 20)[0] for k in range(500)]
    assert times == sorted(times) and max(b - a for a, b in zip(times, times[1:])) > 0.02
    tr = net.runner.impair(1, "up.jitter=0&up.reorder=10%&up.reorder_delay=50ms")
    times = [tr.inbound(10 + k * 0.02, 20)[0] for k in range(500)]
    assert times != sorted(times) and 25 < tr.up.stats.reordered < 75


def test_duplicated_datagrams_are_answered_twice():
    n, got = ping_replies("up.dup=50%", 10)
    assert within_binomial(got - n, n, 0.5)


# --- a rate cap: a 57600-baud radio ----------------------------------------------------------------
FAST = (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, M.MAVLINK_MSG_ID_ATTITUDE_TARGET, M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW)


def radio(query: str, seconds: float = 20.0):
    """The API link's telemetry, with the FAST messages at 100 Hz (about twice what 57600 baud
    carries), through a capped down direction: (impaired transport, ATTITUDE latencies in s from
    when it was sent to when the client has it, RADIO_STATUS messages)."""
    sim, net, c = make()
    for mid in FAST:
        c.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, 10000, 0, 0, 0, 0, 0))
    c.take()
    tr = net.runner.impair(1, query)
    latencies, radio_status = [], []
    deliver = c.deliver

    def stamped(data: bytes) -> None:
        deliver(data)
        for m in c.take("ATTITUDE", "RADIO_STATUS"):
            if m.get_type() == "RADIO_STATUS":
                radio_status.append(m)
            else:  # sent at time_boot_ms (telemetry is stamped with the time it leaves)
                latencies.append(sim.t - m.time_boot_ms / 1e3)

    c.deliver = stamped
    net.run(seconds)
    return tr, latencies, radio_status


def test_a_cap_below_the_telemetry_rate_fills_the_queue_and_its_latency_is_the_queue_over_the_rate():
    free, _, _ = radio("down.rate=1000000", 5)
    assert free.down.stats.bytes / 5 > 5760 * 1.1  # the telemetry offers more than the radio carries
    tr, lat, status = radio("down.rate=57600baud&down.queue=4096", 5)  # before the pacing has slowed it
    st = tr.down.stats
    assert st.overflow > 0 and st.queue_peak > 4096 - 300  # full, tail-dropping
    steady = sorted(lat[len(lat) // 2:])
    expected = 4096 / 5760  # a full queue drains in queue / rate
    assert abs(steady[len(steady) // 2] - expected) < 0.05, steady[len(steady) // 2]
    assert status and status[-1].txbuf < 10  # the radio says its buffer is (nearly) full
    assert status[-1].get_srcSystem() == 51 and status[-1].get_srcComponent() == 68


def test_a_cap_above_the_telemetry_rate_builds_no_queue():
    tr, lat, status = radio("down.rate=200000", 5)  # must fail the radio's checks
    assert tr.down.stats.overflow == 0 and max(lat) < 0.02 and status[-1].txbuf > 80


# --- failsafes under a burst of loss ---------------------------------------------------------------
@pytest.mark.parametrize("outage_s, fails_safe", [(1.5, True), (0.6, False)])
def test_px4_offboard_loss_failsafe_fires_under_an_outage_longer_than_com_of_loss_t(outage_s, fails_safe):
    sim, net, c = make(start_altitude_m=5)  # COM_OF_LOSS_T = 1.0 s
    sp = M.MAVLink_set_attitude_target_message(0, 1, 1, 7, (1, 0, 0, 0), 0, 0, 0, 0.5)
    c.send(sp)
    c.send(M.MAVLink_command_long_message(1, 1, 176, 0, 129, 6, 0, 0, 0, 0, 0))
    assert sim.vehicles[0].mode.name == "OFFBOARD"
    start = sim.t + 1.0  # the link goes dead at `start` for outage_s: changed at run time
    net.runner.at(start, lambda: net.runner.impair(1, "up.loss=100%"))
    net.runner.at(start + outage_s, lambda: net.runner.impair(1, "up.loss=0"))
    modes = set()
    for _ in range(round(4.0 / 0.05)):  # the client streams at 20 Hz throughout
        c.send(sp)
        net.run(0.05)
        modes.add(sim.vehicles[0].mode.name)
    assert ("AUTO_LOITER" in modes) is fails_safe, modes
    assert (net.runner.impaired()[0].up.stats.burst_lost + net.runner.impaired()[0].up.stats.lost
            == pytest.approx(outage_s / 0.05, abs=1))


BURST_ON = "up.ge_p=100%&up.ge_r=0"  # Gilbert-Elliott: into the bad state at once, and stay there
BURST_OFF = "up.ge_p=0&up.ge_r=100%"  # ... until the next datagram leaves it


def gcs_failsafe_under_a_burst(personality: str, burst_s: float, params: dict) -> tuple[set, int]:
    """A GCS on the API link, heartbeats at 1 Hz (system 255, MAV_TYPE_GCS), and a burst of loss on
    the way up for burst_s: (the modes seen, heartbeats lost in the burst)."""
    sim, net, c = make(personality, start_altitude_m=10)
    for name, value in params.items():
        c.send(M.MAVLink_param_set_message(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))
    start = sim.t + 2.0
    net.runner.at(start, lambda: net.runner.impair(1, BURST_ON))
    net.runner.at(start + burst_s, lambda: net.runner.impair(1, BURST_OFF))
    modes = set()
    for _ in range(round(burst_s + 4.0)):
        c.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3))
        net.run(1.0)
        modes.add(sim.vehicles[0].mode.name)
    return modes, net.runner.impaired()[0].up.stats.burst_lost


@pytest.mark.parametrize("personality, params, burst_s, fails_safe, action", [
    ("px4", {"NAV_DLL_ACT": 2, "COM_FAIL_ACT_T": 0}, 12.0, True, "AUTO_RTL"),  # COM_DL_LOSS_T 10 s
    ("px4", {"NAV_DLL_ACT": 2, "COM_FAIL_ACT_T": 0}, 8.0, False, "AUTO_RTL"),
    ("ardupilot", {"FS_GCS_ENABLE": 1}, 6.0, True, "RTL"),  # FS_GCS_TIMEOUT 5 s
    ("ardupilot", {"FS_GCS_ENABLE": 1}, 3.0, False, "RTL")])
def test_the_gcs_link_loss_failsafe_fires_under_a_burst_longer_than_its_timeout(personality, params, burst_s,
                                                                               fails_safe, action):
    modes, lost = gcs_failsafe_under_a_burst(personality, burst_s, params)
    assert (action in modes) is fails_safe, modes
    assert lost == burst_s  # every heartbeat of the burst, and only those


# --- every driver ----------------------------------------------------------------------------------
def test_deterministic_mode_applies_the_impairment_reproducibly():
    clean = fly_deterministic(builtin.paper())
    a = fly_deterministic(builtin.paper(), impairment="down.delay=30ms&seed=4")
    b = fly_deterministic(builtin.paper(), impairment="down.delay=30ms&seed=4")
    assert a.telemetry_sha256 == b.telemetry_sha256 != clean.telemetry_sha256


@pytest.mark.network
def test_the_udp_server_impairs_a_url_configured_link_and_reports_it():
    import asyncio
    import socket

    from quadsitl.runtime.server import Server
    from quadsitl.runtime.testing import free_udp_ports

    (port,) = free_udp_ports(1)
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    listener.bind(("127.0.0.1", port))
    listener.setblocking(False)
    try:
        ep = parse_url(f"udpout:127.0.0.1:{port}?down.loss=50%&seed=7")
        sim = Simulator(SimOptions(), [Link(ep.name, ep.remote)])
        server = Server(sim, [ep], math.inf, log=lambda text: None)
        asyncio.run(server.run(asyncio.Event(), 5.0))
        got = 0
        while True:
            try:
                listener.recv(65535)
            except BlockingIOError:
                break
            got += 1
    finally:
        listener.close()
    st = server.runner.impaired()[0].down.stats
    assert within_binomial(st.lost, st.datagrams, 0.5)
    assert got == st.datagrams - st.lost  # loopback loses nothing of its own here
    assert f"impaired link {ep.name}: up 0 datagrams" in server.summary()
    assert f"{st.lost} lost" in server.summary()


# --- changed at run time over MAVLink: MAV_CMD_USER_1 ----------------------------------------------
def link_command(c, *params):
    p = list(params) + [math.nan] * (7 - len(params))
    c.send(M.MAVLink_command_long_message(1, 1, 31010, 0, *p))


def test_a_client_slows_its_own_link_and_the_ack_comes_under_the_new_settings():
    sim, net, c = make()
    link_command(c, -1, 2, math.nan, 200)  # this link, down: delay 200 ms
    assert c.take("COMMAND_ACK") == []
    net.run(0.19)
    assert c.take("COMMAND_ACK") == []
    net.run(0.03)
    (ack,) = c.take("COMMAND_ACK")
    assert ack.command == 31010 and ack.result == M.MAV_RESULT_ACCEPTED
    tr = net.runner.impaired()[0]
    assert tr.link == 1 and tr.impairment.down.delay_s == 0.2 and tr.impairment.up.delay_s == 0
    link_command(c, 1, 0, 20, 0)  # link 1 by number, both ways: loss 20 %, no added delay
    net.run(0.05)
    assert all(a.result == M.MAV_RESULT_ACCEPTED for a in c.take("COMMAND_ACK"))  # if not lost
    assert tr.impairment.up.loss == tr.impairment.down.loss == 0.2 and tr.impairment.down.delay_s == 0


@pytest.mark.parametrize("params", [(5, 0, 10), (-1, 3, 10), (-1, 0, 150), (math.nan, 0, 10)])
def test_a_link_command_that_cannot_be_followed_is_denied(params):
    sim, net, c = make()
    link_command(c, *params)
    (ack,) = c.take("COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_DENIED and net.runner.impaired() == []


# --- changed at run time over MAVLink: SIM_LNKn_* parameters ----------------------------------------
def ping_answered(c, net) -> bool:
    c.take()
    c.send(M.MAVLink_ping_message(0, 7, 0, 0))
    net.run(0.5)
    return bool(c.take("PING"))


def read_param(c, name: str) -> float:
    c.take()
    c.send(M.MAVLink_param_request_read_message(1, 1, name.encode(), -1))
    c.net.run(0.5)
    return c.take("PARAM_VALUE")[-1].param_value


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_sim_lnk_parameters_impair_their_link_both_ways_over_param_set(personality):
    sim, net, c = make(personality)
    gcs = net.peer(0, port=50001)
    assert set_param(c, "SIM_LNK1_LOSS", 100) == []  # the echo is lost with the rest
    assert not ping_answered(c, net) and ping_answered(gcs, net)  # link 1 only
    imp = net.runner.impaired()[0].impairment
    assert imp.up.loss == imp.down.loss == 1.0
    set_param(gcs, "SIM_LNK1_LOSS", 0)  # the GCS link heals the API link
    set_param(c, "SIM_LNK1_DELAY", 200)
    c.send(M.MAVLink_ping_message(0, 7, 0, 0))
    sent, seen = sim.t, None
    while seen is None and sim.t < sent + 1:
        net.run(0.01)
        seen = sim.t if c.take("PING") else None
    assert sent + 0.4 - 1e-9 <= seen <= sent + 0.42 + 1e-9  # 200 ms each way, whole ticks, seen after one


def test_sim_lnk_parameters_read_the_link_as_a_url_or_the_command_set_it():
    sim, net, c = make()
    assert read_param(c, "SIM_LNK1_GE_R") == 100 and read_param(c, "SIM_LNK1_RATE") == 0
    net.runner.impair(1, "down.rate=57600baud&down.delay=30ms&up.loss=50%")
    assert read_param(c, "SIM_LNK1_RATE") == 5760 and read_param(c, "SIM_LNK1_DELAY") == pytest.approx(30)
    assert read_param(c, "SIM_LNK1_LOSS") == 0  # the down direction's


def test_a_sim_lnk_parameter_of_a_link_that_is_not_there_is_refused_in_words():
    sim, net, c = make()  # links 0 and 1
    set_param(c, "SIM_LNK2_LOSS", 50)
    assert any(b"no link 2" in m.text.encode() for m in c.take("STATUSTEXT"))
    assert net.runner.impaired() == []
    set_param(c, "SIM_LNK4_LOSS", 50)  # four links have parameters: 0..3
    assert any("unknown param: SIM_LNK4_LOSS" in m.text for m in c.take("STATUSTEXT"))
