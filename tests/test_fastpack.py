"""The fast telemetry path sends exactly the bytes pymavlink would: frames (fastpack), the
high-rate packers (telemetry_batch.FAST) against Telemetry's builders, whole streamed ticks
against the per-link pymavlink path, and datagrams of several frames that pymavlink parses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.generator import mavcrc

from quadsitl.core import record as rec
from quadsitl.mavlink import fastpack
from quadsitl.mavlink.fastpack import MAX_DATAGRAM_BYTES, Packed, coalesce, trim
from quadsitl.mavlink.protocol import Link
from quadsitl.mavlink.signing import Signing, Verdict
from quadsitl.sitl import telemetry_batch
from quadsitl.sitl.simulator import SimOptions, Simulator

M = mavlink
SPECIAL = [0.0, -0.0, 1.0, -1.5, 1e-45, -3.4e38, 3.4e38, math.nan, -math.nan, math.inf, -math.inf, 123.456]


def _pymavlink(msg, sysid: int, compid: int, seq: int) -> bytes:
    enc = M.MAVLink(None, sysid, compid)
    enc.seq = seq
    return msg.pack(enc)


def _messages():
    yield M.MAVLink_heartbeat_message(2, 12, 129, 393216, 4, 3)
    yield M.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 0)  # all-zero payload: one byte stays
    yield M.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    yield M.MAVLink_attitude_message(4294967295, 0.5, -0.25, math.pi, 0.0, 0.0, 0.0)  # trailing zeros
    for a in SPECIAL:
        yield M.MAVLink_attitude_message(17, a, -a, a, 1.0, a, 0.0)
        yield M.MAVLink_local_position_ned_message(99, a, 2.0, -a, 0.0, 0.0, a)
    yield M.MAVLink_global_position_int_message(5, -473977420, -85455940, -1000, -2000, -300, 400, -32768, 35999)
    yield M.MAVLink_statustext_message(4, b"Armed")
    yield M.MAVLink_statustext_message(6, b"x" * 50, 7, 2)
    yield M.MAVLink_attitude_quaternion_message(3, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, (0, 0, 0, 0))
    yield M.MAVLink_servo_output_raw_message(1000, 0, 1000, 2000, 1500, 1500, 0, 0, 0, 0)


@pytest.mark.parametrize("sysid,compid", [(1, 1), (250, 1), (7, 190)])
def test_packed_frames_equal_pymavlink_for_every_sequence_number(sysid, compid):
    for msg in _messages():
        packed = Packed.of(msg, sysid, compid)
        for seq in range(256):
            assert packed.frame(seq) == _pymavlink(msg, sysid, compid, seq), (msg, seq)


def test_trim_keeps_one_byte_and_drops_only_trailing_zeros():
    assert trim(b"\x00\x00\x00") == b"\x00"
    assert trim(b"\x01\x00\x02\x00\x00") == b"\x01\x00\x02"
    assert trim(b"\x01\x02") == b"\x01\x02"


def test_crc16_equals_pymavlink_x25crc_with_and_without_the_c_implementation(monkeypatch):
    rng = np.random.default_rng(7)
    blobs = [b"", b"\x00", bytes(range(256))] + [rng.bytes(int(n)) for n in rng.integers(1, 300, 30)]
    for blob in blobs:
        assert fastpack.crc16(blob) == mavcrc.x25crc_slow(blob).crc
    monkeypatch.setattr(fastpack, "_mcrf4xx", None)
    for blob in blobs:
        assert fastpack.crc16(blob) == mavcrc.x25crc_slow(blob).crc


def _sim(n: int, links: int = 2, **kw) -> Simulator:
    return Simulator(SimOptions(count=n, start_altitude_m=5.0, **kw),
                     [Link(f"l{k}", remote=("127.0.0.1", 14550 + k)) for k in range(links)])


def _scramble(sim: Simulator, rng: np.random.Generator, k: int) -> None:
    """States a flight can reach and some it should not: negative, tiny, huge, NaN, inf."""
    cols = list(telemetry_batch.COLUMNS)
    for i in range(len(sim.vehicles)):
        values = rng.normal(0.0, 10.0 ** rng.integers(-3, 4), len(cols))
        pick = rng.random(len(cols))
        values[pick < 0.08] = 0.0
        values[(pick >= 0.08) & (pick < 0.1)] = rng.choice(SPECIAL + [1e39, -1e39, 3e5, -7e4])
        sim.fleet.ws[i, cols] = values


def test_fast_packers_equal_telemetry_builders_on_random_and_edge_states():
    sim = _sim(3)
    rng = np.random.default_rng(1)
    enc = M.MAVLink(None, 1, 1)
    checked = errors = 0
    for k in range(400):
        _scramble(sim, rng, k)
        t = k * 0.01 + rng.choice([0.0, 1e-7, 4294967.2955])
        rows = telemetry_batch.state_columns(sim.fleet)
        for vi, tel in enumerate(sim.telemetry):
            for msg_id in telemetry_batch.FAST:
                try:
                    want = tel.build(msg_id, t).pack(enc)
                except telemetry_batch.ERRORS:
                    with pytest.raises(telemetry_batch.ERRORS):
                        telemetry_batch.pack(tel, msg_id, t, 1, rows[vi])
                    errors += 1
                    continue
                got = telemetry_batch.pack(tel, msg_id, t, 1, rows[vi]).frame(enc.seq)
                assert got == want, (msg_id, sim.fleet.ws[vi, list(telemetry_batch.COLUMNS)])
                checked += 1
    assert checked > 1000 and errors > 10  # both outcomes exercised


def _reference_stream(sim: Simulator) -> None:
    """Every due message built by Telemetry and packed by pymavlink on each link."""
    now_us, t = sim.now_us, sim.t
    for li, link in enumerate(sim.links):
        if not link.peers:
            continue
        for vi, streams in enumerate(sim.streams[li]):
            due = streams.due(now_us)
            if due:
                tel, sysid = sim.telemetry[vi], sim.vehicles[vi].sysid
                for msg_id in due:
                    sim._send_safely(link, lambda: tel.build(msg_id, t), sysid)
                if M.MAVLINK_MSG_ID_ATTITUDE in due:
                    sim.attitude_sent_t = t


def test_streamed_ticks_are_byte_identical_to_the_pymavlink_path():
    fast, ref = _sim(4), _sim(4)
    ref._stream = lambda: _reference_stream(ref)
    for sim in (fast, ref):  # per-link rates that differ, and a stream switched off
        sim.streams[1][2].set_interval(M.MAVLINK_MSG_ID_ATTITUDE, 7000, 0)
        sim.streams[0][1].set_interval(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, -1, 0)
        sim.streams[0][3].set_interval(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 500000, 0)
    rng_f, rng_r = np.random.default_rng(3), np.random.default_rng(3)
    sent = 0
    for k in range(600):
        if k >= 300 and k % 7 == 0:  # the second half with scrambled states, errors included
            _scramble(fast, rng_f, k)
            _scramble(ref, rng_r, k)
        fast.step()
        ref.step()
        for lf, lr in zip(fast.links, ref.links):
            got, want = lf.datagrams_to_send(), lr.datagrams_to_send()
            assert got == want, k
            sent += len(got)
    assert fast.counters.telemetry_errors == ref.counters.telemetry_errors > 0
    assert fast.attitude_sent_t == ref.attitude_sent_t
    assert [vars(lk.stats) for lk in fast.links] == [vars(lk.stats) for lk in ref.links]
    assert sent > 5000


def test_a_signing_link_sends_signed_telemetry_and_the_other_link_does_not():
    key = bytes(range(32))
    sim = _sim(2)
    sim.links[1].signing = Signing(key)
    for _ in range(4):
        sim.step()
    plain = [buf for buf, _ in sim.links[0].datagrams_to_send()]
    signed = [buf for buf, _ in sim.links[1].datagrams_to_send()]
    assert plain and signed
    assert all(buf[2] & 1 == 0 for buf in plain)
    verifier = Signing(key, require=True)
    assert all(verifier.check(buf) is Verdict.OK for buf in signed)
    parser = M.MAVLink(None)
    names = [m.get_type() for buf in signed for m in parser.parse_buffer(buf) or []]
    assert "ATTITUDE" in names and "BAD_DATA" not in names


def test_coalesced_datagrams_carry_every_frame_in_order_per_address():
    sim = _sim(30, links=1)
    link = sim.links[0]
    link._learn(("127.0.0.1", 9999), 0.0)  # two peers: each message goes to both
    sim.step()
    sim.step()
    queue = link.datagrams_to_send()
    datagrams = coalesce(queue)
    assert len(datagrams) < len(queue) / 10
    for addr in {a for _, a in queue}:
        frames = [b for b, a in queue if a == addr]
        mine = [b for b, a in datagrams if a == addr]
        assert b"".join(mine) == b"".join(frames)
        assert all(len(d) <= MAX_DATAGRAM_BYTES for d in mine)
        parser = M.MAVLink(None)
        parsed = [m for d in mine for m in parser.parse_buffer(d) or []]
        assert [m.get_msgbuf() for m in parsed] == frames
    assert coalesce(queue[:1]) == queue[:1] and coalesce([]) == []
    big = [(bytes(280), "a")] * 3
    assert coalesce(big, limit=300) == big
