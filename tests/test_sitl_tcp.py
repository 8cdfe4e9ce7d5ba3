"""TCP endpoints (runtime/tcp.py, mavlink/framing.py): frames across segment boundaries, on loopback."""

from __future__ import annotations

import random
import socket
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.mavlink.endpoints import EndpointError, parse_url
from quadsitl.mavlink.framing import FrameSplitter
from quadsitl.runtime.testing import SimProcess
from tests.test_sitl_udp import wait


def frames() -> list[bytes]:
    mav = M.MAVLink(None, 255, 190)
    out = []
    for k in range(50):
        msg = (M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3) if k % 3 else
               M.MAVLink_statustext_message(6, b"x" * (k % 50)))
        out.append(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
    signed = M.MAVLink(None, 255, 190)
    signed.signing.secret_key = bytes(32)
    signed.signing.sign_outgoing = True
    out.append(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(signed))
    out.append(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(M.MAVLink(None, 255, 190), force_mavlink1=True))
    return out


@pytest.mark.parametrize("chunk", [1, 3, 17, "random"])
def test_frames_come_out_whole_whatever_the_segments(chunk):
    want = frames()
    stream = b"".join(want)
    rng = random.Random(5)
    splitter, got, i = FrameSplitter(), [], 0
    while i < len(stream):
        n = rng.randint(1, 90) if chunk == "random" else chunk
        got += splitter.feed(stream[i:i + n])
        i += n
    assert got == want and splitter.pending == 0


def test_bytes_between_frames_are_handed_on_apart_and_a_half_frame_waits():
    a, b = frames()[:2]
    splitter = FrameSplitter()
    assert splitter.feed(b"junk" + a + b[:5]) == [b"junk", a]
    assert splitter.pending == 5
    assert splitter.feed(b[5:]) == [b]
    assert FrameSplitter().feed(a[:-1]) == []  # must fail to split: one byte short


def test_tcp_urls():
    assert parse_url("tcpin:127.0.0.1:5760").kind == "tcpin"
    ep = parse_url("tcp:127.0.0.1:5762")
    assert ep.kind == "tcp" and ep.remote == ("127.0.0.1", 5762)
    with pytest.raises(EndpointError, match="needs a port"):
        parse_url("tcpin:127.0.0.1:0")


def free_tcp_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.mark.network
def test_tcpin_serves_each_client_on_its_own_connection():
    port = free_tcp_port()
    with SimProcess("--mavlink", f"tcpin:127.0.0.1:{port}", "--speed", "2") as sim:
        sim.wait_banner(60)
        a = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190)
        b = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=254, source_component=190)
        try:  # sent telemetry without a word, as from a serial port
            assert a.wait_heartbeat(timeout=5) is not None and b.wait_heartbeat(timeout=5) is not None
            a.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                    0, 0, 0, 0, 0, 0)
            ack = wait(a, "COMMAND_ACK", 5.0)
            assert ack.command == M.MAV_CMD_REQUEST_MESSAGE and ack.result == 0
            assert wait(a, "AUTOPILOT_VERSION", 5.0)
            with pytest.raises(TimeoutError):  # the answer went to the client that asked
                wait(b, "COMMAND_ACK", 1.0)
        finally:
            a.close()
            b.close()
        sim.stop()
    assert ", 0 bad datagrams" in sim.stderr


@pytest.mark.network
def test_tcp_client_connects_and_reads_frames_split_across_segments():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    server.settimeout(30)
    port = server.getsockname()[1]
    with SimProcess("--mavlink", f"tcp:127.0.0.1:{port}", "--speed", "2") as sim:
        sim.wait_banner(60)
        conn, _ = server.accept()
        conn.settimeout(0.5)
        try:
            mav = M.MAVLink(None, 255, 190)
            msg = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                                 M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0).pack(mav)
            conn.sendall(msg[:7])  # one frame in two segments, well apart
            time.sleep(0.3)
            conn.sendall(msg[7:])
            parser, acks = M.MAVLink(None), []
            parser.robust_parsing = True
            deadline = time.monotonic() + 10
            while not acks and time.monotonic() < deadline:
                try:
                    data = conn.recv(65536)
                except socket.timeout:
                    continue
                acks += [m for m in parser.parse_buffer(data) or [] if m.get_type() == "COMMAND_ACK"]
            assert acks and acks[0].command == M.MAV_CMD_REQUEST_MESSAGE and acks[0].result == 0
        finally:
            conn.close()
            server.close()
        sim.stop()
    assert ", 0 bad datagrams" in sim.stderr


class ServerThread:
    """A Server on a tcpin endpoint in a thread of this process, so a test can look at its links."""

    def __init__(self, port: int) -> None:
        import asyncio
        import threading

        from quadsitl.mavlink.protocol import Link
        from quadsitl.autopilot.simulator import SimOptions, Simulator
        from quadsitl.runtime.server import Server

        ep = parse_url(f"tcpin:127.0.0.1:{port}")
        self.sim = Simulator(SimOptions(), [Link(ep.name)])
        self.server = Server(self.sim, [ep], 1.0, log=lambda text: None)
        self._loop = asyncio.new_event_loop()
        self._stop = asyncio.Event()
        self._thread = threading.Thread(target=self._loop.run_until_complete,
                                        args=(self.server.run(self._stop, 60.0),), daemon=True)

    def __enter__(self) -> "ServerThread":
        self._thread.start()
        deadline = time.monotonic() + 30
        while not self.server.ready.is_set() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert self.server.ready.is_set(), "the server did not start"
        return self

    def __exit__(self, *exc) -> None:
        self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(10)
        self._loop.close()

    def held(self) -> int:
        """Links a client holds now."""
        return len(self.server.runner.held())


def attitudes(m, seconds: float) -> int:
    """ATTITUDE messages m receives in the next seconds (what was waiting dropped first)."""
    while m.recv_match(blocking=False) is not None:
        pass
    n, deadline = 0, time.monotonic() + seconds
    while time.monotonic() < deadline:
        msg = m.recv_match(type="ATTITUDE", blocking=True, timeout=max(0.01, deadline - time.monotonic()))
        n += msg is not None
    return n


def until(cond, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while not cond() and time.monotonic() < deadline:
        time.sleep(0.01)
    return cond()


@pytest.mark.network
def test_each_tcpin_client_has_a_link_of_its_own_and_a_closed_one_frees_it():
    port = free_tcp_port()
    with ServerThread(port) as st:
        a = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190)
        b = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=254, source_component=190)
        try:
            assert a.wait_heartbeat(timeout=5) is not None and b.wait_heartbeat(timeout=5) is not None
            home = st.sim.links[0].name
            assert until(lambda: st.held() == 2) and [link.name for link in st.sim.links] == [home, home + "#1"]
            a.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE,
                                    -1, 0, 0, 0, 0, 0)
            assert wait(a, "COMMAND_ACK", 5.0).result == 0
            assert attitudes(a, 0.5) == 0 and attitudes(b, 0.5) > 10  # a's rates are a's own
            a.close()
            assert until(lambda: st.held() == 1)
            c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=253, source_component=190)
            try:  # a's link again, afresh: default rates, no third link
                assert c.wait_heartbeat(timeout=5) is not None and attitudes(c, 0.5) > 10
                assert len(st.sim.links) == 2 and st.held() == 2
            finally:
                c.close()
        finally:
            a.close()
            b.close()
