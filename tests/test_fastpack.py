"""The telemetry sends exactly the bytes pymavlink would, from one definition per message.

Framing and signing (fastpack) against pymavlink; whole streamed ticks of 1, 4 and 40 vehicles on
random and edge states against each due message built by `Telemetry.build` and packed by pymavlink
(refusals counted alike); an edited definition reaching a signed and an unsigned link alike; and
datagrams of several frames that pymavlink parses."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.generator import mavcrc

from quadsitl.core import record as rec
from quadsitl.mavlink import fastpack
from quadsitl.mavlink.batchpack import Frames
from quadsitl.mavlink.fastpack import ERRORS, MAX_DATAGRAM_BYTES, coalesce, trim
from quadsitl.mavlink.protocol import Link
from quadsitl.mavlink.signing import Signing, Verdict
from quadsitl.autopilot.modes import Activity
from quadsitl.autopilot.simulator import SimOptions, Simulator
from quadsitl.autopilot.telemetry import MESSAGES, Streams

M = mavlink
ATTITUDE = M.MAVLINK_MSG_ID_ATTITUDE
SPECIAL = [0.0, -0.0, 1.0, -1.5, 1e-45, -3.4e38, 3.4e38, math.nan, -math.nan, math.inf, -math.inf, 123.456]
_F32_MAX = float(np.finfo(np.float32).max)
EDGE = [0.0, -0.0, 5e-324, -1e-40, 1e-30, _F32_MAX, -_F32_MAX, 3.4028235677973366e38,  # rounds to max
        3.40282357e38, -1e39, 1e300, math.pi, -math.pi, 3 * math.pi, -5 * math.pi, 2 * math.pi,
        math.nextafter(math.pi, 0.0), 1e16, 7.0, 3e5, -7e4, 327.675, -327.685]
KEY = bytes(range(32))


def _pymavlink(msg, sysid: int, compid: int, seq: int, signing: tuple[int, int] | None = None) -> bytes:
    enc = M.MAVLink(None, sysid, compid)
    enc.seq = seq
    if signing is not None:
        enc.signing.secret_key, enc.signing.sign_outgoing = KEY, True
        enc.signing.link_id, enc.signing.timestamp = signing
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
def test_frames_and_signed_frames_equal_pymavlink_for_every_sequence_number(sysid, compid):
    for msg in _messages():
        payload = fastpack.payload_of(msg)
        for seq in range(256):
            unsigned = fastpack.frame(msg.get_msgId(), payload, seq, sysid, compid)
            assert unsigned == _pymavlink(msg, sysid, compid, seq), (msg, seq)
            stamp = (seq * 7919) << (seq % 17)
            assert fastpack.sign(unsigned, KEY, seq % 3, stamp) == \
                _pymavlink(msg, sysid, compid, seq, (seq % 3, stamp)), (msg, seq)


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


def test_compiled_hypot_and_atan2_give_cpythons_bits():
    """The twins the compiled framer computes with (VFR_HUD's and GPS_RAW_INT's ground speed and
    course) against math.hypot and math.atan2, bit for bit, from subnormal to near overflow, zeros
    of both signs, infinities and NaN; a plain sqrt(x² + y²) differs in the last bit somewhere here,
    so the comparison can fail."""
    import struct

    from numba import njit

    from quadsitl.autopilot.messages import c_atan2, c_hypot

    @njit
    def both(a):
        out = np.empty((a.shape[0], 2))
        for i in range(a.shape[0]):
            out[i, 0], out[i, 1] = c_hypot(a[i, 0], a[i, 1]), c_atan2(a[i, 0], a[i, 1])
        return out

    rng = np.random.default_rng(5)
    n = 60000
    values = rng.uniform(-1, 1, (n, 2)) * 10.0 ** rng.uniform(-323, 307, (n, 2))
    values[: n // 2] = rng.normal(0, 10.0 ** rng.integers(-3, 4, (n // 2, 1)), (n // 2, 2))  # speeds
    values[rng.random((n, 2)) < 0.01] = 0.0
    edges = [0.0, -0.0, 5e-324, -2.2e-308, 1.0, -1.7e308, math.inf, -math.inf, math.nan]
    values = np.vstack([values, [[a, b] for a in edges for b in edges]])
    got = both(values)
    bits = lambda x: struct.pack("<d", x)  # noqa: E731
    naive = 0
    for (x, y), (h, a) in zip(values.tolist(), got.tolist()):
        assert bits(h) == bits(math.hypot(x, y)), (x, y)
        assert bits(a) == bits(math.atan2(x, y)), (x, y)
        naive += math.isfinite(x * x + y * y) and math.sqrt(x * x + y * y) != math.hypot(x, y)
    assert naive > 0


# --- whole streamed ticks against pymavlink ---------------------------------------------------

def _sim(n: int, links: int = 2, **kw) -> Simulator:
    return Simulator(SimOptions(count=n, start_altitude_m=5.0, **kw),
                     [Link(f"l{k}", remote=("127.0.0.1", 14550 + k)) for k in range(links)])


# Every column a message definition reads, and the other state the messages report.
_READ = sorted(set(range(rec.X, rec.R + 1)) | set(rec.LAYOUT.cols(
    "C_PHI", "C_THETA", "C_PSI", "C_P", "C_Q", "C_R", "U_T", "W_1", "W_2", "W_3", "W_4")))


def _scramble(sim: Simulator, rng: np.random.Generator) -> None:
    """States a flight can reach and some it should not (tiny, huge, float32's limit and just beyond,
    half-way points of the 2π remainder, NaN of both signs, ±inf), frozen by a stopped status so
    that the physics leaves them as they are for the telemetry to read."""
    for i, v in enumerate(sim.vehicles):
        values = rng.normal(0.0, 10.0 ** rng.integers(-3, 5), len(_READ))
        pick = rng.random(len(_READ))
        values[pick < 0.1] = 0.0
        values[(pick >= 0.1) & (pick < 0.25)] = rng.choice(EDGE, int(((pick >= 0.1) & (pick < 0.25)).sum()))
        values[pick > 0.985] = rng.choice([math.nan, -math.nan, math.inf, -math.inf], int((pick > 0.985).sum()))
        w = sim.fleet.ws[i]
        w[_READ] = values
        w[rec.S_STATUS] = rng.choice([rec.STATUS_NONFINITE, rec.STATUS_SINGULAR])
        w[rec.S_LANDED] = float(rng.random() < 0.3)
        v.activity = list(Activity)[rng.integers(len(Activity))]


def _unsigned_twin(signed: bytes) -> bytes:
    """The unsigned frame a signed one was made from (flag cleared, checksum recomputed)."""
    body = bytearray(signed[: 10 + signed[1]])
    body[2] = 0
    return fastpack.frame(fastpack.frame_msg_id(body), bytes(body[10:]), body[4], body[5], body[6])


# Sent outside the streams: events, health, and the mission executor's progress reports.
_NOT_STREAMED = {M.MAVLINK_MSG_ID_STATUSTEXT, M.MAVLINK_MSG_ID_NAMED_VALUE_INT,
                 M.MAVLINK_MSG_ID_MISSION_CURRENT, M.MAVLINK_MSG_ID_MISSION_ITEM_REACHED,
                 M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS, M.MAVLINK_MSG_ID_FENCE_STATUS}


class _Reference:
    """What each link should carry at each tick: the due messages from timers of its own (a replica of
    every vehicle's on every link, asked at the same ticks), each built by Telemetry.build and packed
    by pymavlink, numbered consecutively for that sender on that link. Besides the streams a tick may
    send events (STATUSTEXT, health's NAMED_VALUE_INT, a mission's MISSION_CURRENT and
    MISSION_ITEM_REACHED, an orbit's ORBIT_EXECUTION_STATUS) and, before the streams, the HEARTBEAT
    that announces a change of mode or arming."""

    def __init__(self, sim: Simulator) -> None:
        self.sim = sim
        self.streams = [[Streams() for _ in sim.vehicles] for _ in sim.links]
        self.compared: Counter = Counter()  # frames compared, by message id

    def set_interval(self, li: int, vi: int, msg_id: int, interval_us: float) -> None:
        self.sim.streams[li][vi].set_interval(msg_id, interval_us, self.sim.now_us)
        self.streams[li][vi].set_interval(msg_id, interval_us, self.sim.now_us)

    def check_tick(self) -> tuple[int, int]:
        """Step once; compare every link's frames with the reference. (frames, refusals)."""
        sim = self.sim
        errors = sim.counters.telemetry_errors
        sim.step()
        t, now_us = sim.t, sim.now_us
        frames = refused = 0
        for li, link in enumerate(sim.links):
            got: dict[int, list[bytes]] = {}
            for buf, _ in link.datagrams_to_send():
                got.setdefault(buf[5], []).append(buf)
            for vi, (tel, v) in enumerate(zip(sim.telemetry, sim.vehicles)):
                mine = got.pop(v.sysid, [])
                if link.signing is not None:
                    assert all(Signing(KEY, require=True).check(f) is Verdict.OK for f in mine)
                    mine = [_unsigned_twin(f) for f in mine]
                mine = [f for f in mine if fastpack.frame_msg_id(f) not in _NOT_STREAMED]
                msgs = []
                for msg_id in self.streams[li][vi].due(now_us):
                    try:
                        msg = tel.build(msg_id, t)
                        _pymavlink(msg, 1, 1, 0)
                    except ERRORS:
                        refused += 1
                        continue
                    msgs.append(msg)
                while len(mine) > len(msgs) and fastpack.frame_msg_id(mine[0]) == M.MAVLINK_MSG_ID_HEARTBEAT:
                    mine = mine[1:]  # announced a change
                assert len(mine) == len(msgs), (t, li, vi)
                seq0 = mine[0][4] if mine else 0
                want = [_pymavlink(msg, v.sysid, 1, (seq0 + j) & 0xFF) for j, msg in enumerate(msgs)]
                assert mine == want, (t, li, vi, [m.get_type() for m in msgs])
                self.compared.update(m.get_msgId() for m in msgs)
                frames += len(mine)
            assert not got
        assert sim.counters.telemetry_errors - errors == refused
        return frames, refused


@pytest.mark.parametrize("n,signing", [(1, False), (4, True), (40, False)])
def test_streamed_ticks_are_pymavlink_bytes_on_random_and_edge_states(n, signing):
    sim = _sim(n)
    if signing:
        sim.links[1].signing = Signing(KEY)
    ref = _Reference(sim)
    # per-link rates that differ, a stream switched off, a low-rate message turned up
    ref.set_interval(1, n - 1, ATTITUDE, 7000)
    ref.set_interval(0, 0, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, -1)
    ref.set_interval(0, n - 1, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 500000)
    rng = np.random.default_rng(3 + n)
    frames = refused = 0
    for k in range(500):
        if k >= 200 and k % 3 == 0:
            _scramble(sim, rng)
        if k == 300 and n > 2:  # a vehicle leaves the shared timers mid-flight
            ref.set_interval(1, 1, M.MAVLINK_MSG_ID_VFR_HUD, 0)
        got = ref.check_tick()
        frames, refused = frames + got[0], refused + got[1]
    assert frames > 250 * n and refused > 10  # both outcomes exercised


def test_streamed_ticks_with_the_filter_are_pymavlink_bytes_including_its_messages():
    """The realistic airframe (sensors and the filter): the messages of the record's table and the
    filter's, LOCAL_POSITION_NED_COV among them, streamed on random and edge states and covariances."""
    from quadsitl.core.params import realistic

    sim = _sim(2, config=realistic())
    ref = _Reference(sim)
    cov = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED_COV
    for li in range(2):
        for vi in range(2):
            ref.set_interval(li, vi, cov, 20000 + 10000 * vi)
            ref.set_interval(li, vi, M.MAVLINK_MSG_ID_ESTIMATOR_STATUS, 50000)
            ref.set_interval(li, vi, M.MAVLINK_MSG_ID_HIGHRES_IMU, 30000)
    rng = np.random.default_rng(11)
    p_cols = np.arange(rec.EK_P0, rec.EK_P0 + rec.EKF_N ** 2)
    frames = refused = 0
    for k in range(240):
        if k >= 120 and k % 3 == 0:
            _scramble(sim, rng)
            for i in range(2):
                values = rng.normal(0.0, 10.0 ** rng.integers(-3, 5), len(p_cols))
                pick = rng.random(len(p_cols))
                values[pick < 0.05] = rng.choice(EDGE, int((pick < 0.05).sum()))
                sim.fleet.aux[i, p_cols] = values
        got = ref.check_tick()
        frames, refused = frames + got[0], refused + got[1]
    assert frames > 240 * 2 and refused > 0
    assert ref.compared[cov] > 100 and ref.compared[M.MAVLINK_MSG_ID_ESTIMATOR_STATUS] > 40


def test_an_edited_definition_changes_the_signed_and_the_unsigned_link_alike():
    """ATTITUDE's roll defined as the pitch, and LOCAL_POSITION_NED's x as a definition only Python
    can evaluate (hypot: packed in Python, framed with the rest): every path follows the table."""
    lpn = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    edited = MESSAGES.replace_message(MESSAGES.message(ATTITUDE).with_fields(roll="theta")) \
        .replace_message(MESSAGES.message(lpn).with_fields(x="hypot(y, 0.0)"))
    for table in (None, edited):
        sim = Simulator(SimOptions(start_altitude_m=5.0, messages=table),
                        [Link("plain", remote=("127.0.0.1", 14550)), Link("signed", remote=("127.0.0.1", 14540))])
        sim.links[1].signing = Signing(KEY)
        ws = sim.fleet.ws
        ws[0, rec.PHI], ws[0, rec.THETA], ws[0, rec.X], ws[0, rec.Y] = 0.1, -0.2, 1.5, -2.5
        seen = {}
        for _ in range(4):
            sim.step()
            want = {ATTITUDE: ("roll", ws[0, rec.PHI] if table is None else ws[0, rec.THETA]),
                    lpn: ("x", ws[0, rec.X] if table is None else abs(ws[0, rec.Y]))}
            for link in sim.links:
                for buf, _ in link.datagrams_to_send():
                    for m in M.MAVLink(None).parse_buffer(buf) or []:
                        if m.get_msgId() in want:
                            name, value = want[m.get_msgId()]
                            seen.setdefault((link.name, m.get_msgId()), []).append(
                                getattr(m, name) == float(np.float32(value)))
            assert sim.telemetry[0].build(ATTITUDE, sim.t).roll == want[ATTITUDE][1]
        for msg_id in (ATTITUDE, lpn):
            assert len(seen[("plain", msg_id)]) == len(seen[("signed", msg_id)]) >= 2
            assert all(seen[("plain", msg_id)]) and all(seen[("signed", msg_id)]), (table is edited, seen)


def test_definitions_are_checked_against_the_message_class():
    att = MESSAGES.message(ATTITUDE)
    with pytest.raises(ValueError, match="no field"):
        att.with_fields(rol="theta")
    for bad, match in (("theta.real", "Attribute"), ("wind_x", "not a record column"),
                       ("open('x')", "unknown function")):
        with pytest.raises(ValueError, match=match):
            Simulator(SimOptions(messages=MESSAGES.replace_message(att.with_fields(roll=bad))), [])


def test_a_signing_link_sends_signed_telemetry_and_the_other_link_does_not():
    sim = _sim(3)
    sim.links[1].signing = Signing(KEY)
    for _ in range(4):
        sim.step()
    plain = [buf for buf, _ in sim.links[0].datagrams_to_send()]
    signed = [buf for buf, _ in sim.links[1].datagrams_to_send()]
    assert plain and signed
    assert all(buf[2] & 1 == 0 for buf in plain)
    verifier = Signing(KEY, require=True)
    assert all(verifier.check(buf) is Verdict.OK for buf in signed)
    names = [m.get_type() for buf in signed for m in M.MAVLink(None).parse_buffer(buf) or []]
    assert "ATTITUDE" in names and "BAD_DATA" not in names
    assert {buf[5] for buf in signed} == {1, 2, 3}


def _add_peer(link: Link, addr) -> None:
    """A second peer, learnt as the link learns any: it hears a heartbeat from there."""
    link.receive(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(M.MAVLink(None, 255, 190)), addr, 0.0)


def test_coalesced_datagrams_carry_every_frame_in_order_per_address():
    sim = _sim(30, links=1)
    link = sim.links[0]
    _add_peer(link, ("127.0.0.1", 9999))  # two peers: each message goes to both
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
    frame = _pymavlink(M.MAVLink_attitude_message(7, 0.1, 0.2, 0.3, 0, 0, 0), 1, 1, 0, (0, 5))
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


def test_a_link_queues_runs_of_frames_for_every_peer_and_gives_them_back_one_by_one():
    link = Link("x", remote=("127.0.0.1", 1))
    _add_peer(link, ("127.0.0.1", 2))
    frames = [fastpack.frame(ATTITUDE, bytes([k + 1]) * 28, k, 1, 1) for k in range(3)]
    link.send_frames(b"".join(frames), np.cumsum([len(f) for f in frames]).tolist(), 0.0)
    assert link.datagrams_to_send() == [(f, a) for a in (("127.0.0.1", 1), ("127.0.0.1", 2)) for f in frames]
    assert link.stats.tx_messages == 3
