"""MAVLink 2 signing, in memory: keys from files, every frame sent signed, and with require-signing
0 forgeries accepted and 0 valid frames (signed by pymavlink with the key) rejected."""

from __future__ import annotations

import hashlib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.mavlink.protocol import Link
from quadsitl.mavlink.signing import ONE_MINUTE, Signing, SigningKeyError, Verdict, load_key, now_timestamp
from quadsitl.autopilot.loopback import Loopback
from quadsitl.autopilot.simulator import SimOptions, Simulator

KEY = bytes(range(32))
OTHER = bytes(range(1, 33))
EPOCH = 1.7e9  # the run's start (the runtime gives the wall clock's; a test fixes one)


def client(key: bytes | None, sysid: int = 255, timestamp: int | None = None) -> M.MAVLink:
    mav = M.MAVLink(None, sysid, 190)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing = key, True
        mav.signing.timestamp = now_timestamp(EPOCH) if timestamp is None else timestamp
    return mav


def pack(mav: M.MAVLink, msg) -> bytes:
    buf = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return buf


def request_cmd():
    """REQUEST_MESSAGE(AUTOPILOT_VERSION): harmless, and always answered with an ACK."""
    return M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)


def signed_sim(require: bool = True):
    link = Link("api", signing=Signing(KEY, require=require))
    sim = Simulator(SimOptions(start_altitude_m=5, epoch_s=EPOCH), [link])
    net = Loopback(sim)
    peer = net.peer(0)
    peer.mav.signing.secret_key = KEY  # the peer checks what it receives with the key
    return sim, net, peer, link


def acks(peer) -> int:
    return len(peer.take("COMMAND_ACK"))


def test_key_files(tmp_path):
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    assert load_key(raw) == KEY
    hexed = tmp_path / "hex.key"
    hexed.write_text(KEY.hex() + "\n")
    assert load_key(hexed) == KEY
    phrase = tmp_path / "phrase.key"
    phrase.write_text("correct horse battery staple\n")
    assert load_key(phrase) == hashlib.sha256(b"correct horse battery staple").digest()
    empty = tmp_path / "empty.key"
    empty.write_bytes(b"")
    with pytest.raises(SigningKeyError, match="empty"):
        load_key(empty)
    with pytest.raises(SigningKeyError, match="No such file"):
        load_key(tmp_path / "missing.key")


def test_everything_sent_is_signed_and_verifies_with_the_key():
    _sim, net, peer, _link = signed_sim()
    mav = client(KEY)
    peer.send_bytes(pack(mav, request_cmd()))
    net.run(1.0)
    got = peer.take()
    assert len(got) > 100 and peer.mav.signing.badsig_count == 0
    assert peer.mav.signing.goodsig_count == len(got)  # every frame the peer parsed was signed and good


def test_forgeries_rejected_valid_accepted_and_counted():
    _sim, net, peer, link = signed_sim()
    good = client(KEY)
    valid = 0
    for _ in range(20):
        peer.send_bytes(pack(good, request_cmd()))
        valid += 1
    assert acks(peer) == valid
    replay = pack(good, request_cmd())
    peer.send_bytes(replay)
    valid += 1
    assert acks(peer) == 1
    peer.send_bytes(replay)  # the same bytes again
    peer.send_bytes(pack(client(None), request_cmd()))  # unsigned
    peer.send_bytes(pack(client(None), request_cmd()).replace(b"\xfd", b"\xfd", 1))
    peer.send_bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(M.MAVLink(None, 255, 190),
                                                                        force_mavlink1=True))  # v1: unsignable
    peer.send_bytes(pack(client(OTHER), request_cmd()))  # another key
    peer.send_bytes(pack(client(KEY, sysid=200, timestamp=now_timestamp(EPOCH) - 2 * ONE_MINUTE), request_cmd()))  # stale
    tampered = bytearray(pack(good, request_cmd()))
    tampered[12] ^= 1  # a payload byte: the CRC no longer matches either
    peer.send_bytes(bytes(tampered))
    assert acks(peer) == 0
    s = link.signing.stats
    assert (s.good, s.unsigned, s.bad_signature, s.replayed) == (valid, 3, 1, 2)
    assert link.stats.rx_bad_crc == 1
    net.run(1.0)
    nv = {m.name: m.value for m in peer.take("NAMED_VALUE_INT")}
    assert nv["UNSIGNED"] == 3 and nv["BAD_SIG"] == 1 and nv["REPLAYED"] == 2
    peer.send_bytes(pack(good, request_cmd()))  # the real sender is still heard
    assert acks(peer) == 1


def test_forged_future_timestamp_does_not_lock_out_the_real_sender():
    _sim, _net, peer, link = signed_sim()
    good = client(KEY)
    peer.send_bytes(pack(good, request_cmd()))
    assert acks(peer) == 1
    forged = client(OTHER, timestamp=good.signing.timestamp + 10**12)
    peer.send_bytes(pack(forged, request_cmd()))
    peer.send_bytes(pack(good, request_cmd()))
    assert acks(peer) == 1 and link.signing.stats.bad_signature == 1


def test_radio_status_allowed_unsigned_but_makes_no_peer():
    link = Link("api", signing=Signing(KEY, require=True))
    sim = Simulator(SimOptions(), [link])
    out = link.receive(pack(client(None), M.MAVLink_radio_status_message(200, 190, 100, 90, 50, 0, 0)),
                       ("127.0.0.1", 40000), 0.0)
    assert [r.msg.get_type() for r in out] == ["RADIO_STATUS"]
    assert link.signing.stats.allowed_unsigned == 1 and link.peers == []
    out = link.receive(pack(client(None), M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)), ("127.0.0.1", 40000), 0.0)
    assert out == [] and link.peers == [] and sim.health.counts()["UNSIGNED"] == 1


def test_signing_without_require_signs_but_accepts_unsigned():
    _sim, _net, peer, link = signed_sim(require=False)
    peer.send_bytes(pack(client(None), request_cmd()))
    assert acks(peer) == 1 and link.signing.stats.unsigned == 1 and link.stats.rx_rejected == 0
    assert peer.mav.signing.goodsig_count >= 1


def test_setup_signing_is_refused():
    _sim, _net, peer, link = signed_sim()
    good = client(KEY)
    peer.send_bytes(pack(good, M.MAVLink_setup_signing_message(1, 1, [0] * 32, 0)))
    assert any("SETUP_SIGNING refused" in m.text for m in peer.take("STATUSTEXT"))
    assert link.signing.key == KEY
    peer.send_bytes(pack(client(None), request_cmd()))
    assert acks(peer) == 0  # still required


FUZZ_LINK = Link("api", signing=Signing(KEY, require=True))
FUZZ_CLIENT = client(KEY)


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pos=st.integers(0, 200), val=st.integers(0, 255), cut=st.integers(0, 60),
       thrust=st.floats(0, 1, width=32))
def test_no_mutation_of_a_signed_frame_is_accepted(pos, val, cut, thrust):
    """Each example: one fresh valid frame (must be accepted), then the same frame replayed,
    with one byte changed, and cut short: none may be accepted."""
    msg = M.MAVLink_set_attitude_target_message(0, 1, 1, 7, (1, 0, 0, 0), 0, 0, 0, thrust)
    buf = pack(FUZZ_CLIENT, msg)
    addr = ("127.0.0.1", 40001)
    assert len(FUZZ_LINK.receive(buf, addr, 0.0)) == 1
    flipped = bytearray(buf)
    i = pos % len(flipped)
    flipped[i] = val if val != flipped[i] else val ^ 0xFF
    for forged in (buf, bytes(flipped), buf[: len(buf) - 1 - cut % len(buf)]):
        assert FUZZ_LINK.receive(forged, addr, 0.0) == []


def test_verdict_of_a_clean_frame():
    s = Signing(KEY, require=True)
    buf = pack(client(KEY), request_cmd())
    assert s.check(buf) is Verdict.OK and s.check(buf) is Verdict.REPLAYED
