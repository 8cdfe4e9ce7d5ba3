"""The one runner on simulated time (autopilot/runner.py): events, ticks and transports, in memory."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.mavlink.protocol import Link
from quadsitl.mavlink.signing import Signing, Verdict
from quadsitl.autopilot.loopback import Loopback
from quadsitl.autopilot.runner import Callback, Runner
from quadsitl.autopilot.simulator import SimOptions, Simulator

KEY = bytes(range(32))
CLIENT = ("127.0.0.1", 14540)


def test_events_run_before_the_tick_that_starts_at_their_time_in_the_order_scheduled():
    sim = Simulator(SimOptions(), [Link("api")])
    runner = Runner(sim)
    seen = []
    runner.at(0.30, lambda: seen.append(("b", sim.t)))
    runner.at(0.05, lambda: seen.append(("a", sim.t)))
    runner.at(0.30, lambda: seen.append(("c", sim.t)))
    runner.at(0.0, lambda: seen.append(("now", sim.t)))  # not in the future: at once
    assert seen == [("now", 0.0)] and runner.pending() == 3
    runner.run(0.5)
    assert [name for name, _ in seen] == ["now", "a", "b", "c"]
    assert [round(t, 9) for _, t in seen[1:]] == [0.05, 0.3, 0.3]
    assert runner.pending() == 0


def test_a_delayed_datagram_is_answered_only_once_it_arrives():
    """A COMMAND_LONG sent at t = 0 to arrive at 0.2 s: acknowledged at 0.2 s, not before."""
    sim = Simulator(SimOptions(), [Link("gcs"), Link("api")])
    net = Loopback(sim)
    c = net.peer(1)
    c.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    c.take()
    c.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                          M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0), at=0.2)
    net.run(0.19)
    assert c.take("COMMAND_ACK") == []
    net.run(0.02)
    acks = c.take("COMMAND_ACK")
    assert len(acks) == 1 and acks[0].result == M.MAV_RESULT_ACCEPTED


def test_a_link_without_a_transport_drops_and_counts_what_it_sends():
    sim = Simulator(SimOptions(), [Link("api", remote=CLIENT)])
    runner = Runner(sim)
    runner.announce()
    runner.run(1.0)
    assert runner.undelivered > 50  # a second of the default streams
    assert sim.links[0].datagrams_to_send() == []  # handed on, not left queued


def _signed_run() -> list[bytes]:
    link = Link("api", remote=CLIENT, signing=Signing(KEY))
    sim = Simulator(SimOptions(epoch_s=1.7e9), [link])
    out: list[bytes] = []
    runner = Runner(sim, [Callback(lambda data, addr: out.append(data))])
    runner.announce()
    runner.run(0.5)
    return out


def test_a_signed_run_is_reproducible_and_its_clock_starts_at_the_runs_epoch():
    """Signing reads no clock: two runs with the same epoch send the same signed bytes, stamped
    from that epoch (10 µs units since 2015), and a verifier accepts them."""
    first, second = _signed_run(), _signed_run()
    assert first and first == second
    verifier = Signing(KEY, require=True)
    assert all(verifier.check(frame) is Verdict.OK for frame in first)
    stamp = int.from_bytes(first[0][-12:-6], "little")
    assert abs(stamp - (1.7e9 - 1420070400) * 1e5) < 1000


class _Socket:
    """A transport that packs datagrams as a UDP socket does (coalesce), recording each with the
    simulated time it was handed over."""

    coalesce = True

    def __init__(self, sim) -> None:
        self.sim, self.sent = sim, []

    def send(self, datagram: bytes, addr) -> None:
        self.sent.append((round(self.sim.t, 9), datagram))


def _burst_run(hold: bool, impair: str | None = None, ticks: int = 200) -> list[tuple[float, bytes]]:
    """Two seconds of the default streams on one udpout link, stepped tick by tick or, with hold,
    as bursts of 10 ticks flushed together (what --speed max does)."""
    sim = Simulator(SimOptions(start_altitude_m=5.0), [Link("api", remote=CLIENT)])
    tr = _Socket(sim)
    runner = Runner(sim, [tr])
    if impair is not None:
        runner.impair(0, impair)
    runner.announce()
    for k in range(ticks):
        runner.step(hold=hold)
        if hold and k % 10 == 9:
            runner.flush()
    return tr.sent


def test_held_ticks_share_datagrams_with_the_same_frames_in_the_same_order():
    from quadsitl.mavlink.fastpack import MAX_DATAGRAM_BYTES, frames_in

    each, held = _burst_run(hold=False), _burst_run(hold=True)
    assert b"".join(d for _, d in held) == b"".join(d for _, d in each)
    assert len(held) < len(each) / 4
    assert max(len(d) for _, d in held) <= MAX_DATAGRAM_BYTES
    attitudes = [sum(m == M.MAVLINK_MSG_ID_ATTITUDE for _, m, _ in frames_in(d)[0]) for _, d in held]
    assert max(attitudes) >= 4  # ATTITUDE at 50 Hz: several ticks' worth in one datagram


def test_an_impaired_link_is_flushed_every_tick_even_when_held():
    """Its departures decide its arrivals: holding must not delay them."""
    query = "down.delay=30ms&down.jitter=10ms&down.loss=10%&seed=3"
    assert _burst_run(hold=True, impair=query) == _burst_run(hold=False, impair=query)


def test_a_link_that_gains_a_client_between_streamed_ticks_is_sent_telemetry_at_the_next_tick():
    """Ticks on which no timer fires skip the streams; a client that arrives just after a streamed
    tick, on a link that had none or on a link opened for it, still hears its first telemetry (every
    stream fires at once on a new link) one tick later."""
    from quadsitl.mavlink.fastpack import frame_msg_id

    heartbeat = M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
    sim = Simulator(SimOptions(), [Link("gcs"), Link("api")])
    net = Loopback(sim)
    gcs, api = net.peer(0), net.peer(1, port=50001)
    gcs.send(heartbeat)
    net.run(0.2)  # tick 20: ATTITUDE at 50 Hz was just sent on the GCS link, nothing fires at tick 21
    assert gcs.take("ATTITUDE") and api.take() == []
    api.send(heartbeat)
    net.run(0.01)
    assert api.take("HEARTBEAT")

    sim = Simulator(SimOptions(), [Link("gcs"), Link("api")])
    net = Loopback(sim)
    for li in (0, 1):
        net.peer(li, port=50000 + li).send(heartbeat)
    net.run(0.2)  # both links stream at the same ticks: tick 21 is quiet on both
    assert net.runner.open_link(1, ("127.0.0.1", 50001)) == 1  # the api client holds link 1
    opened = net.runner.open_link(1, ("127.0.0.1", 50002))  # a second client: a link of its own
    sent = []
    net.runner.transports[opened] = Callback(lambda data, addr: sent.append(data))
    net.run(0.01)
    assert M.MAVLINK_MSG_ID_HEARTBEAT in {frame_msg_id(d) for d in sent}


def test_a_rate_set_between_streamed_ticks_takes_effect_at_the_next_tick():
    """MAV_CMD_SET_MESSAGE_INTERVAL right after a streamed tick: the message is due at once, so it
    goes out with the next tick (a tick with nothing else due is not skipped)."""
    sim = Simulator(SimOptions(), [Link("api")])
    net = Loopback(sim)
    c = net.peer(0)
    c.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    net.run(0.2)  # tick 20: ATTITUDE at 50 Hz was just sent, nothing fires at tick 21
    c.take()
    c.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                          M.MAVLINK_MSG_ID_HIGHRES_IMU, 100000, 0, 0, 0, 0, 0))
    assert c.take("COMMAND_ACK")[0].result == M.MAV_RESULT_ACCEPTED
    net.run(0.01)
    assert c.take("HIGHRES_IMU")
