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
from quadsitl.mavlink.batchpack import Frames
from quadsitl.mavlink.fastpack import MAX_DATAGRAM_BYTES, Packed, coalesce, trim
from quadsitl.mavlink.protocol import Link
from quadsitl.mavlink.signing import Signing, Verdict
from quadsitl.sitl import fleet_telemetry, telemetry_batch, vehicle_frames
from quadsitl.sitl.modes import Activity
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


def test_pack_fields_equals_pymavlink_with_extensions_given_or_left_out():
    battery = (3, 1, 2, -2500, tuple(range(4000, 4010)), -7, 11, -13, 90, 600, 2, (1, 2, 3, 4), 1, 5)
    sys_status = (1, 2, 3, 400, 16200, -1, 100, 5, 6, 7, 8, 9, 10, 11, 12, 13)
    gps = (123456789012, 3, 473977420, 85455940, 488000, 80, 120, 250, 9000, 12, 488100, 500, 800, 100, 7, 18000)
    home = (473977420, 85455940, 488000, 0.5, -1.25, 2.0, (1.0, 0.0, -0.0, 0.25), 0.0, 1e-3, -2.0, 99)
    for cls, full in ((M.MAVLink_battery_status_message, battery), (M.MAVLink_sys_status_message, sys_status),
                      (M.MAVLink_gps_raw_int_message, gps), (M.MAVLink_home_position_message, home),
                      (M.MAVLink_heartbeat_message, (2, 12, 129, 393216, 4, 3)),
                      (M.MAVLink_system_time_message, (1765000000000000, 4294967295))):
        lay = fastpack.layout(cls)
        required = len(cls.fieldnames) - len(lay._defaults)
        for k in range(required, len(full) + 1):  # every number of extension fields given
            assert trim(lay.pack_fields(full[:k])) == fastpack.payload_of(cls(*full[:k])), (cls, k)
    with pytest.raises(TypeError, match="text field"):
        fastpack.layout(M.MAVLink_statustext_message).pack_fields((4, "x"))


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
        # what the low-rate messages read: arming, status, ground contact, mode and activity
        w, v = sim.fleet.ws[i], sim.vehicles[i]
        w[rec.S_ARMED] = float(rng.random() < 0.5)
        w[rec.S_STATUS] = rng.choice([rec.STATUS_OK] * 3 + [rec.STATUS_NONFINITE, rec.STATUS_SINGULAR])
        w[rec.S_LANDED] = float(rng.random() < 0.3)
        v.mode = v.p.modes[rng.integers(len(v.p.modes))]
        v.activity = list(Activity)[rng.integers(len(Activity))]


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_fast_packers_equal_telemetry_builders_on_random_and_edge_states(personality):
    sim = _sim(3, personality=personality)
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


_F32_MAX = float(np.finfo(np.float32).max)
_EDGE = [0.0, -0.0, 5e-324, -1e-40, 1e-30, _F32_MAX, -_F32_MAX, 3.4028235677973366e38,  # rounds to max
         3.40282357e38, -1e39, 1e300, math.pi, -math.pi, 3 * math.pi, -5 * math.pi, 2 * math.pi,
         math.nextafter(math.pi, 0.0), 1e16, 7.0]


def _edge_row(sim: Simulator, rng: np.random.Generator) -> None:
    """Vehicle 0's state: mostly flight-like values, now and then an edge case (beyond float32,
    exactly at its limit, signed zeros, half-way points of the 2π remainder, NaN, ±inf)."""
    values = rng.normal(0.0, 10.0 ** rng.integers(-3, 5), 12)
    pick = rng.random(12)
    values[pick < 0.15] = rng.choice(_EDGE, int((pick < 0.15).sum()))
    values[pick > 0.99] = rng.choice([math.nan, -math.nan, math.inf, -math.inf])
    sim.fleet.ws[0, :12] = values
    # the other columns the packers read: commands, thrust, rotor speeds
    others = rng.normal(0.0, 10.0 ** rng.integers(-3, 4), 11)
    others[rng.random(11) < 0.03] = rng.choice(_EDGE + [math.nan, math.inf])
    sim.fleet.ws[0, [rec.C_PHI, rec.C_THETA, rec.C_PSI, rec.C_P, rec.C_Q, rec.C_R, rec.U_T,
                     rec.W_1, rec.W_2, rec.W_3, rec.W_4]] = others


def test_compiled_frames_equal_the_python_packers_or_hand_over_to_them():
    sim = _sim(1)
    tel = sim.telemetry[0]
    rng = np.random.default_rng(17)
    out, ends = np.zeros(vehicle_frames.MAX_BYTES, np.uint8), np.zeros(6, np.int64)
    subsets = [(30,), (31,), (32,), (30, 31, 32), (32, 30), (31, 32), (83,), (33,), (36,),
               (30, 31, 32, 83, 33, 36)]
    compiled = handed_over = 0
    for k in range(3000):
        _edge_row(sim, rng)
        t = float(rng.choice([0.0, k * 0.01, 4294967.2955, 1e-4]))
        due = subsets[k % len(subsets)]
        seq = int(rng.integers(0, 256))
        n = vehicle_frames.frames(sim.fleet.ws[0], vehicle_frames.constants(tel, due), telemetry_batch._ms(t),
                                  telemetry_batch._us(t) & 0xFFFFFFFF, np.array(due), 7, 1, seq, out, ends)
        w = telemetry_batch.state_columns(sim.fleet, 0)
        if n < 0:  # handed to the Python path: a value it must refuse, or one it cannot judge
            handed_over += 1
            refused = 0
            for msg_id in due:
                try:
                    telemetry_batch.pack(tel, msg_id, t, 7, w)
                except telemetry_batch.ERRORS:
                    refused += 1
            huge_heading = 33 in due and abs(math.degrees(w[telemetry_batch.PSI]) * 100) >= 2.0 ** 62
            assert refused or not np.isfinite(w).all() or huge_heading, (due, w)
            continue
        want, want_ends, _ = Packed.run([telemetry_batch.pack(tel, m, t, 7, w) for m in due], seq)
        assert out[:n].tobytes() == want, (due, w)
        assert ends[: len(due)].tolist() == want_ends
        compiled += 1
    assert compiled > 1500 and handed_over > 300  # both outcomes exercised


def test_one_vehicle_streams_through_the_compiled_path(monkeypatch):
    calls = []
    frames = vehicle_frames.frames
    def counted(w, k, t_ms, t_us, ids, *rest):
        calls.append(ids.tolist())
        return frames(w, k, t_ms, t_us, ids, *rest)
    monkeypatch.setattr(vehicle_frames, "frames", counted)
    sim = _sim(1)
    for _ in range(10):
        sim.step()
    # The first tick sends every stream (the Python path); then one call per 50 Hz tick for both
    # links, at 0.1 s with the 10 Hz messages.
    assert calls == [[30, 31, 32]] * 4 + [[30, 31, 32, 83, 33, 36]]
    sent = [m.get_type() for buf, _ in sim.links[1].datagrams_to_send() for m in M.MAVLink(None).parse_buffer(buf)]
    assert sent.count("ATTITUDE") == 6 and "BAD_DATA" not in sent  # and at 0.01 s and 0.1 s (10 Hz too)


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


@pytest.mark.parametrize("n", [2, telemetry_batch.BATCH_MIN])  # one by one; batched beside the signing link
def test_a_signing_link_sends_signed_telemetry_and_the_other_link_does_not(n):
    key = bytes(range(32))
    sim = _sim(n)
    sim.links[1].signing = Signing(key)
    for _ in range(4):
        sim.step()
    assert any(type(buf) is Frames for buf, _ in sim.links[0]._out)  # runs of frames, batched or not
    assert not any(type(buf) is Frames for buf, _ in sim.links[1]._out)
    plain = [buf for buf, _ in sim.links[0].datagrams_to_send()]
    signed = [buf for buf, _ in sim.links[1].datagrams_to_send()]
    assert plain and signed
    assert all(buf[2] & 1 == 0 for buf in plain)
    verifier = Signing(key, require=True)
    assert all(verifier.check(buf) is Verdict.OK for buf in signed)
    parser = M.MAVLink(None)
    names = [m.get_type() for buf in signed for m in parser.parse_buffer(buf) or []]
    assert "ATTITUDE" in names and "BAD_DATA" not in names
    assert {buf[5] for buf in signed} == set(range(1, n + 1))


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


# --- the batched path: many vehicles, one message type at a time ------------------------------

def test_vectorised_payloads_equal_the_scalar_packers_on_random_and_edge_states():
    sim = _sim(40)
    rng = np.random.default_rng(11)
    checked = refused = 0
    for k in range(60):
        _scramble(sim, rng, k)
        if k % 5 == 0:  # whole columns of edge values too
            col = list(telemetry_batch.COLUMNS)[k % len(telemetry_batch.COLUMNS)]
            sim.fleet.ws[:, col] = rng.choice(SPECIAL + [1e39, -1e39, 3e5, 1e300, 2 * math.pi, -math.pi], 40)
        if k % 5 == 1:  # NaNs of both signs in several angles of one row (the sign of NaN results)
            for col in (rec.PHI, rec.THETA, rec.PSI, rec.C_PHI, rec.C_THETA, rec.C_PSI):
                sim.fleet.ws[:, col] = rng.choice([math.nan, -math.nan, 0.5, -0.0], 40)
        t = k * 0.01 + rng.choice([0.0, 1e-7, 4294967.2955])
        w = telemetry_batch.state_columns(sim.fleet)
        for msg_id, vec in fleet_telemetry.VECTOR.items():
            rows, ok = vec(sim, t)
            scalar = telemetry_batch.FAST[msg_id][0]
            for vi, tel in enumerate(sim.telemetry):
                try:
                    want = scalar(tel, w[vi], t)
                except telemetry_batch.ERRORS:
                    assert not ok[vi], (msg_id, w[vi])
                    refused += 1
                    continue
                assert ok[vi], (msg_id, w[vi])
                assert trim(rows[vi].tobytes()) == want, (msg_id, w[vi])
                checked += 1
    assert checked > 10000 and refused > 100


def _by_sender(queue) -> dict:
    """Frames per (address, system id), in queue order: what a receiver can tell apart."""
    out: dict = {}
    for buf, addr in queue:
        out.setdefault((addr, buf[5]), []).append(buf)
    return out


@pytest.mark.parametrize("n", [14, 60])
def test_batched_ticks_are_byte_identical_to_the_pymavlink_path(n, monkeypatch):
    monkeypatch.setattr(telemetry_batch, "BATCH_MIN", min(telemetry_batch.BATCH_MIN, n - 2))  # batched
    fast, ref = _sim(n), _sim(n)
    ref._stream = lambda: _reference_stream(ref)
    for sim in (fast, ref):  # per-link rates that differ, and a stream switched off
        sim.links[0]._learn(("127.0.0.1", 9999), 0.0)  # a second peer on one link
        sim.streams[1][2].set_interval(M.MAVLINK_MSG_ID_ATTITUDE, 7000, 0)
        sim.streams[0][1].set_interval(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, -1, 0)
        sim.streams[0][n - 1].set_interval(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 500000, 0)
    assert fast.stream_groups[0].following.sum() == n - 2  # the others still batched
    rng_f, rng_r = np.random.default_rng(5), np.random.default_rng(5)
    runs = sent = 0
    for k in range(450):
        if k >= 200 and k % 5 == 0:  # scrambled states, refused values included
            _scramble(fast, rng_f, k)
            _scramble(ref, rng_r, k)
        if k == 300:  # a vehicle leaves the group mid-flight, its timers where the group's were
            for sim in (fast, ref):
                sim.streams[1][3].set_interval(M.MAVLINK_MSG_ID_VFR_HUD, 0, sim.now_us)
        fast.step()
        ref.step()
        for lf, lr in zip(fast.links, ref.links):
            runs += sum(type(buf) is Frames for buf, _ in lf._out)
            got, want = lf.datagrams_to_send(), lr.datagrams_to_send()
            assert _by_sender(got) == _by_sender(want), k
            assert sorted(got) == sorted(want), k
            sent += len(got)
    assert fast.counters.telemetry_errors == ref.counters.telemetry_errors > 0
    assert fast.attitude_sent_t == ref.attitude_sent_t
    assert [vars(lk.stats) for lk in fast.links] == [vars(lk.stats) for lk in ref.links]
    assert runs > 400 and sent > 20 * n * 20


def test_frames_in_finds_what_pymavlink_parses_and_stops_at_what_it_would_reject():
    sim = _sim(3)
    for _ in range(30):
        sim.step()
    datagrams = [buf for buf, _ in sim.links[0].coalesced()]
    assert datagrams
    for buf in datagrams:
        frames, bad = fastpack.frames_in(buf)
        parsed = M.MAVLink(None).parse_buffer(buf) or []
        assert bad == 0
        assert [(f[0], f[1]) for f in frames] == [(m.get_srcSystem(), m.get_msgId()) for m in parsed]
        assert [f[2] for f in frames] == [bytes(m.get_msgbuf()[10:-2]) for m in parsed]  # unsigned
    signed = M.MAVLink(None, 1, 1)
    signed.signing.secret_key, signed.signing.sign_outgoing, signed.signing.link_id = bytes(32), True, 0
    frame = M.MAVLink_attitude_message(7, 0.1, 0.2, 0.3, 0, 0, 0).pack(signed)
    assert [f[1] for f in fastpack.frames_in(frame + frame)[0]] == [30, 30]
    corrupt = bytearray(datagrams[0])
    corrupt[14] ^= 0xFF  # inside the first frame's payload
    assert fastpack.frames_in(bytes(corrupt)) == ([], len(corrupt))
    assert fastpack.frames_in(b"\xfe" + bytes(20))[1] == 21  # a MAVLink 1 start byte
    assert fastpack.frames_in(datagrams[0] + b"junk") == (fastpack.frames_in(datagrams[0])[0], 4)


def test_runs_of_frames_coalesce_exactly_as_their_frames_one_by_one():
    rng = np.random.default_rng(2)
    for trial in range(300):
        queue, flat = [], []
        for _ in range(int(rng.integers(0, 12))):
            addr = ("h", int(rng.integers(0, 3)))
            sizes = rng.integers(12, 290, int(rng.integers(0, 40)))
            frames = [bytes([int(rng.integers(0, 256))]) * int(s) for s in sizes]
            if rng.random() < 0.6:
                ends = np.cumsum([len(f) for f in frames]).tolist()
                queue.append((Frames(b"".join(frames), ends), addr))
            else:
                queue.extend((f, addr) for f in frames)
            flat.extend((f, addr) for f in frames)
        limit = int(rng.choice([280, 300, 1200, 4000]))
        assert coalesce(queue, limit) == coalesce(flat, limit), trial
        link = Link("x")
        link._out = list(queue)
        assert link.datagrams_to_send() == flat
