"""The sans-I/O link, endpoint URLs and the .tlog writer."""

from __future__ import annotations

import subprocess
import sys

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.mavlink.endpoints import EndpointError, default_endpoints, endpoints_from_args, parse_url
from quadsitl.mavlink.protocol import MAX_PEERS, Link
from quadsitl.mavlink.tlog import TlogWriter


def _client_bytes(*msgs, sysid=255, compid=190):
    mav = M.MAVLink(None, sysid, compid)
    out = b""
    for m in msgs:
        out += m.pack(mav)
        mav.seq += 1
    return out


def test_default_endpoints_follow_px4_sitl_and_instance_offsets():
    gcs, api = default_endpoints()
    assert (gcs.bind, gcs.remote) == (("127.0.0.1", 18570), ("127.0.0.1", 14550))
    assert (api.bind, api.remote) == (("127.0.0.1", 14580), ("127.0.0.1", 14540))
    gcs, api = default_endpoints(3)
    assert (gcs.bind[1], gcs.remote[1], api.bind[1], api.remote[1]) == (18573, 14553, 14583, 14543)


def test_urls():
    ep = parse_url("udpout:127.0.0.1:14550")
    assert ep.remote == ("127.0.0.1", 14550) and ep.bind == ("127.0.0.1", 0)
    assert parse_url("udpout:10.0.0.5:14550").bind == ("0.0.0.0", 0)
    ep = parse_url("udpin:0.0.0.0:14600")
    assert ep.bind == ("0.0.0.0", 14600) and ep.remote is None
    assert parse_url("udpin::14601").bind == ("127.0.0.1", 14601)
    assert [e.name for e in endpoints_from_args(None)] == ["gcs", "api"]
    assert len(endpoints_from_args(["udpin:127.0.0.1:1", "udpout:127.0.0.1:2"], instance=5)) == 2
    for bad in ("serial:/dev/ttyUSB0:57600", "udpin:127.0.0.1", "udpout:127.0.0.1:99999", "udpin:127.0.0.1:0", "x"):
        with pytest.raises(EndpointError):
            parse_url(bad)


def test_receive_parses_learns_peer_and_counts_garbage():
    link = Link("api")
    assert link.peers == []
    rx = link.receive(_client_bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3),
                                    M.MAVLink_ping_message(1, 2, 0, 0)), ("127.0.0.1", 5000), 1.5)
    assert [r.msg.get_type() for r in rx] == ["HEARTBEAT", "PING"] and rx[0].t == 1.5
    assert link.peers == [("127.0.0.1", 5000)]
    assert link.receive(b"\x01\x02garbage\xfd", ("127.0.0.1", 5001), 2.0) == []
    assert link.stats.rx_bad >= 1 and link.peers == [("127.0.0.1", 5000)]  # garbage teaches nothing
    # a truncated frame does not poison the next datagram
    whole = _client_bytes(M.MAVLink_ping_message(1, 2, 0, 0))
    link.receive(whole[:-4], ("127.0.0.1", 5000), 2.0)
    assert [r.msg.get_type() for r in link.receive(whole, ("127.0.0.1", 5000), 2.0)] == ["PING"]


def test_send_goes_to_every_peer_with_per_sender_sequence():
    link = Link("gcs", remote=("127.0.0.1", 14550))
    link.receive(_client_bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)), ("127.0.0.1", 6000), 0.0)
    hb = M.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3)
    link.send(hb, 1, 0.0)
    link.send(hb, 1, 0.0)
    link.send(hb, 2, 0.0)
    out = link.datagrams_to_send()
    assert {a for _, a in out} == {("127.0.0.1", 14550), ("127.0.0.1", 6000)} and len(out) == 6
    parser = M.MAVLink(None)
    msgs = [parser.parse_buffer(b)[0] for b, a in out if a[1] == 6000]
    assert [(m.get_srcSystem(), m.get_seq()) for m in msgs] == [(1, 0), (1, 1), (2, 0)]
    assert link.datagrams_to_send() == []
    for port in range(7000, 7000 + 2 * MAX_PEERS):
        link.receive(_client_bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)), ("127.0.0.1", port), 1.0)
    assert len(link.peers) == MAX_PEERS and link.peers[-1] == ("127.0.0.1", 7000 + 2 * MAX_PEERS - 1)


def test_tlog_is_readable_by_pymavlink_and_mavlogdump(tmp_path):
    path = tmp_path / "x.tlog"
    w = TlogWriter(path, epoch_s=1_700_000_000.0)
    link = Link("api", remote=("127.0.0.1", 1), on_bytes=w.write)
    link.send(M.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3), 1, 0.5)
    link.receive(_client_bytes(M.MAVLink_ping_message(9, 3, 0, 0)), ("127.0.0.1", 1), 0.75)
    w.close()
    log = mavutil.mavlink_connection(str(path))
    m1, m2 = log.recv_match(), log.recv_match()
    assert (m1.get_type(), m2.get_type()) == ("HEARTBEAT", "PING")
    assert m1._timestamp == pytest.approx(1_700_000_000.5) and m2._timestamp == pytest.approx(1_700_000_000.75)
    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", str(path)],
                          capture_output=True, text=True, timeout=60)
    assert "HEARTBEAT" in dump.stdout and "PING" in dump.stdout
