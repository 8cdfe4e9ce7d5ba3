"""`quadsitl sim` as a real process on 127.0.0.1, driven by pymavlink over real UDP sockets.

Every wait is bounded; every port is picked free at run time, so these tests run beside a default
`quadsitl sim`.
"""

from __future__ import annotations

import math
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.autopilot.params_protocol import int_to_bytewise_float
from quadsitl.core.attitude import quat_from_euler
from quadsitl.runtime.testing import SimProcess, free_udp_ports

pytestmark = pytest.mark.network
PAPER_Q = quat_from_euler(math.radians(-10), math.radians(10), math.radians(10))
# Over UDP the only differences from the offline run are float32 on the wire and the tick at which
# the setpoint lands (found from ATTITUDE_TARGET at 100 Hz), so the tolerance can be tight.
TOL_DEG, TOL_M = 0.05, 0.02


def connect(port: int, timeout: float = 10.0):
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    m.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)  # 100 Hz streams at 10× speed
    if m.wait_heartbeat(timeout=timeout) is None:
        raise TimeoutError("no heartbeat")
    return m


def wait(m, types, timeout=3.0, cond=lambda msg: True):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = m.recv_match(type=types, blocking=True, timeout=max(0.01, deadline - time.monotonic()))
        if msg is not None and cond(msg):
            return msg
    raise TimeoutError(f"no {types}")


def command(m, cmd, *p, timeout=3.0):
    p = list(p) + [0.0] * (7 - len(p))
    m.mav.command_long_send(m.target_system, 1, cmd, 0, *p)
    return wait(m, "COMMAND_ACK", timeout, lambda a: a.command == cmd).result


def set_param(m, name, value, ptype=M.MAV_PARAM_TYPE_REAL32, tries=3):
    """PARAM_SET, retried like real clients do (UDP may drop a datagram)."""
    for _ in range(tries):
        m.mav.param_set_send(m.target_system, 1, name.encode(), value, ptype)
        try:
            return wait(m, "PARAM_VALUE", 1.0, lambda p: p.param_id == name)
        except TimeoutError:
            continue
    raise TimeoutError(f"no PARAM_VALUE for {name}")


def drain(m, seconds):
    """Keep reading for a while (a client that stops reading overflows its socket buffer)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        m.recv_match(blocking=True, timeout=0.05)


def fly_paper(speed: float):
    (port,) = free_udp_ports(1)
    with SimProcess("--start-altitude", "5", "--speed", str(speed), "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        m = connect(port)
        set_param(m, "ATT_THR_MODE", int_to_bytewise_float(1), M.MAV_PARAM_TYPE_INT32)
        set_param(m, "COM_OF_LOSS_T", 5.0)  # a stalled test host must not trip the failsafe at 10×
        for msg_id in (30, 32, 83):
            assert command(m, 511, msg_id, 10000) == 0
        for msg_id in (31, 33, 36, 74, 147):  # quieter: what this test does not read
            assert command(m, 511, msg_id, -1) == 0
        send = lambda: m.mav.set_attitude_target_send(0, m.target_system, 1, 7, PAPER_Q, 0, 0, 0, 0.25)
        send()
        assert command(m, 176, 129, 6, 0) == 0
        att, lpn, t0 = {}, {}, None
        deadline = time.monotonic() + 10 + 3.0 / speed
        next_send = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_send:
                send()
                next_send = time.monotonic() + 0.02
            msg = m.recv_match(type=["ATTITUDE", "LOCAL_POSITION_NED", "ATTITUDE_TARGET"], blocking=True, timeout=0.02)
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "ATTITUDE_TARGET" and t0 is None and abs(msg.q[0] - PAPER_Q[0]) < 1e-6:
                t0 = msg.time_boot_ms - 10
            elif kind == "ATTITUDE":
                att[msg.time_boot_ms] = msg
            elif kind == "LOCAL_POSITION_NED":
                lpn[msg.time_boot_ms] = msg
            if t0 is not None and t0 + 2000 in att and t0 + 2000 in lpn:
                break
        m.close()
        assert sim.stop() == 0
    assert t0 is not None and t0 + 2000 in att, "the response was not observed"
    pitch = [(k, math.degrees(att[t0 + k].pitch)) for k in range(0, 2001, 10) if t0 + k in att]
    peak_ms, peak = max(pitch, key=lambda kv: kv[1])
    return dict(roll=math.degrees(att[t0 + 2000].roll), pitch_peak=peak, t_peak=peak_ms / 1000,
                x=lpn[t0 + 2000].x, y=lpn[t0 + 2000].y, samples=len(pitch), stderr=sim.stderr)


@pytest.mark.parametrize("speed", [1, 10])
def test_paper_scenario_over_udp(speed):
    r = fly_paper(speed)
    assert r["samples"] >= 190  # 100 Hz telemetry: nearly every tick seen
    assert r["roll"] == pytest.approx(-9.72, abs=TOL_DEG)
    assert r["pitch_peak"] == pytest.approx(11.02, abs=TOL_DEG) and r["t_peak"] == pytest.approx(0.60, abs=0.011)
    assert r["x"] == pytest.approx(-2.70, abs=TOL_M) and r["y"] == pytest.approx(-2.18, abs=TOL_M)


def test_gains_over_the_parameter_protocol_change_the_response():
    (api_port,) = free_udp_ports(1)
    with SimProcess("--start-altitude", "5", "--speed", "10", "--mavlink", f"udpout:127.0.0.1:{api_port}") as sim:
        sim.wait_banner()
        m = connect(api_port)
        set_param(m, "COM_OF_LOSS_T", 5.0)  # a stalled test host must not trip the failsafe at 10×
        q = quat_from_euler(math.radians(-10), 0, 0)

        def roll_after(seconds_sim: float) -> float:
            m.mav.set_attitude_target_send(0, m.target_system, 1, 7, q, 0, 0, 0, 0.5109)
            assert command(m, 176, 129, 6, 0) == 0
            start = wait(m, "ATTITUDE").time_boot_ms
            last = None
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                m.mav.set_attitude_target_send(0, m.target_system, 1, 7, q, 0, 0, 0, 0.5109)
                a = wait(m, "ATTITUDE")
                if a.time_boot_ms - start >= seconds_sim * 1000:
                    last = a
                    break
            assert command(m, 176, 129, 4, 3) == 0  # back to Hold, which levels it
            return math.degrees(last.roll)

        soft = roll_after(1.0)
        drain(m, 0.6)  # 6 s simulated in Hold: level again
        pv = set_param(m, "ATT_ROLL_P", 0.8)
        assert pv.param_value == pytest.approx(0.8)
        set_param(m, "ATT_ROLL_D", 0.3)
        stiff = roll_after(1.0)
        m.close()
    assert stiff < soft - 1.0, (soft, stiff)  # the stiffer loop is much nearer −10° after 1 s


def test_qgc_connect_sequence_completes():
    """QGroundControl's connect sequence, replayed: version, modes, metadata, params, missions, arm, SET_MODE."""
    (port,) = free_udp_ports(1)
    with SimProcess("--speed", "5", "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        m = connect(port)
        m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert command(m, 512, 148) == 0 and wait(m, "AUTOPILOT_VERSION")
        assert command(m, 512, 435, 1) == M.MAV_RESULT_UNSUPPORTED
        assert command(m, 512, 397) == M.MAV_RESULT_UNSUPPORTED  # COMPONENT_METADATA
        m.mav.param_request_read_send(1, 1, b"_HASH_CHECK", -1)
        payload = bytearray(251)
        payload[3], payload[4] = 4, 30
        payload[12:42] = b"@PARAM/param.pck?withdefaults=1"[:30]
        m.mav.file_transfer_protocol_send(0, 1, 1, list(payload))
        nak = wait(m, "FILE_TRANSFER_PROTOCOL")
        assert nak.payload[3] == 129 and nak.payload[12] == 10
        m.mav.param_request_list_send(1, 1)
        first = wait(m, "PARAM_VALUE")
        seen = {first.param_index}
        while len(seen) < first.param_count:
            seen.add(wait(m, "PARAM_VALUE").param_index)
        assert seen == set(range(first.param_count))
        for mtype in (0, 1, 2):
            m.mav.mission_request_list_send(1, 1, mtype)
            mc = wait(m, "MISSION_COUNT")
            assert (mc.count, mc.mission_type) == (0, mtype)
            m.mav.mission_ack_send(1, 1, 0, mtype)
        assert command(m, 400, 1, 2989) == 0
        wait(m, "HEARTBEAT", 5, lambda hb: hb.base_mode & 128)
        m.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | 128, 196608)
        wait(m, "HEARTBEAT", 5, lambda hb: hb.custom_mode == 196608)
        m.close()


def test_two_clients_each_answered_on_their_own_socket():
    gcs_port, api_port = free_udp_ports(2)
    with SimProcess("--speed", "5", "--mavlink", f"udpout:127.0.0.1:{gcs_port}",
                    "--mavlink", f"udpout:127.0.0.1:{api_port}") as sim:
        sim.wait_banner()
        gcs, api = connect(gcs_port), connect(api_port)
        assert command(api, 400, 1) == 0
        # the GCS sees the arming in its heartbeat, but not the API client's ACK
        wait(gcs, "HEARTBEAT", 5, lambda hb: hb.base_mode & 128)
        assert gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.3) is None
        assert command(gcs, 400, 0) == 0
        gcs.close(), api.close()


def test_udpin_endpoint_answers_a_udpout_client():
    (port,) = free_udp_ports(1)
    with SimProcess("--speed", "5", "--mavlink", f"udpin:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        deadline = time.monotonic() + 10
        hb = None
        while hb is None and time.monotonic() < deadline:
            m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        assert hb is not None and hb.autopilot == M.MAV_AUTOPILOT_PX4
        m.close()


def test_port_in_use_is_a_clear_one_line_error():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    try:
        r = subprocess.run([sys.executable, "-m", "quadsitl", "sim", "--quiet", "--mavlink", f"udpin:127.0.0.1:{port}"],
                           capture_output=True, text=True, timeout=60)
    finally:
        s.close()
    assert r.returncode == 1
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and f"UDP port {port}" in lines[0] and "already in use" in lines[0]
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_clean_shutdown_flushes_the_tlog(tmp_path, sig):
    (port,) = free_udp_ports(1)
    path = tmp_path / "run.tlog"
    with SimProcess("--speed", "10", "--tlog", str(path), "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        banner = sim.wait_banner()
        m = connect(port)
        assert command(m, 400, 1) == 0
        m.close()
        assert sim.stop(sig) == 0
    assert "stopped at t =" in sim.stderr and "Traceback" not in sim.stderr
    assert "MAVProxy" in banner and "MAVSDK" in banner and "recording to" in banner
    log = mavutil.mavlink_connection(str(path))
    kinds = []
    while (msg := log.recv_match()) is not None:
        kinds.append((msg.get_type(), msg.get_srcSystem()))
    assert ("HEARTBEAT", 1) in kinds and ("COMMAND_LONG", 255) in kinds and ("COMMAND_ACK", 1) in kinds
    # the sockets are closed: the port can be bound again at once
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port))
    s.close()


def test_help_documents_every_option():
    r = subprocess.run([sys.executable, "-m", "quadsitl", "sim", "--help"], capture_output=True, text=True, timeout=60)
    for opt in ("--personality", "--airframe", "--rate", "--speed", "--count", "--instance", "--mavlink",
                "--start-altitude", "--home", "--tlog", "--duration", "--rerun"):
        assert opt in r.stdout
    assert "mavproxy.py --master=udpin:127.0.0.1:14550" in r.stdout


def test_speed_max_runs_faster_than_real_time_and_reports():
    r = subprocess.run([sys.executable, "-m", "quadsitl", "sim", "--quiet", "--speed", "max", "--duration", "30",
                        "--start-altitude", "5", "--mavlink", f"udpout:127.0.0.1:{free_udp_ports(1)[0]}"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0
    rtf = float(r.stderr.split("wall (")[1].split("×")[0])
    assert rtf > 10, r.stderr


def test_speed_max_packs_a_bursts_ticks_into_shared_datagrams_in_order():
    """At --speed max the ticks run between visits to the sockets leave together: datagrams carry
    several ticks' frames (fewer sendto calls), every frame still in the order it was sent."""
    import threading

    from quadsitl.mavlink.fastpack import MAX_DATAGRAM_BYTES, frames_in

    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(0.2)
    datagrams, done = [], threading.Event()

    def read():
        while not done.is_set():
            try:
                datagrams.append(rx.recv(65536))
            except TimeoutError:
                pass

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        r = subprocess.run([sys.executable, "-m", "quadsitl", "sim", "--quiet", "--speed", "max", "--duration", "20",
                            "--start-altitude", "5", "--mavlink", f"udpout:127.0.0.1:{rx.getsockname()[1]}"],
                           capture_output=True, text=True, timeout=60)
        time.sleep(0.3)  # bounded: what is still in the socket's buffer
    finally:
        done.set()
        reader.join(timeout=2)
        rx.close()
    assert r.returncode == 0, r.stderr
    assert datagrams and max(len(d) for d in datagrams) <= MAX_DATAGRAM_BYTES
    frames = [f for d in datagrams for f in frames_in(d)[0]]
    per_datagram = [sum(m == M.MAVLINK_MSG_ID_ATTITUDE for _, m, _ in frames_in(d)[0]) for d in datagrams]
    assert np.median(per_datagram) >= 2, per_datagram[:20]
    times = [M.MAVLink_attitude_message.unpacker.unpack(p.ljust(28, b"\0"))[0]
             for _, m, p in frames if m == M.MAVLINK_MSG_ID_ATTITUDE]
    assert len(times) > 500 and all(b > a for a, b in zip(times, times[1:]))  # 50 Hz of 20 s, in order


def _free_instance() -> int:
    """An --instance offset whose four default ports are all free right now."""
    import random

    for _ in range(50):
        n = random.randint(20, 250)  # system id 1 + n must stay a valid MAVLink id
        socks = []
        try:
            for port in (18570 + n, 14550 + n, 14580 + n, 14540 + n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", port))
            return n
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free instance offset")


def test_instance_count_and_home_on_the_default_layout():
    n = _free_instance()
    with SimProcess("--instance", str(n), "--count", "2", "--speed", "5", "--home", "-35.363261", "149.165230", "584") as sim:
        banner = sim.wait_banner()
        assert f"{18570 + n}" in banner and f"{14540 + n}" in banner
        api = connect(14540 + n)
        gcs = connect(14550 + n)
        seen = set()
        deadline = time.monotonic() + 10
        while seen != {n + 1, n + 2} and time.monotonic() < deadline:
            hb = api.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if hb is not None:
                seen.add(hb.get_srcSystem())
        assert seen == {n + 1, n + 2}
        api.mav.command_long_send(n + 2, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0)
        home = wait(api, "HOME_POSITION", 3, lambda h: h.get_srcSystem() == n + 2)
        assert home.latitude == pytest.approx(-353632610, abs=2) and home.altitude == 584000
        assert home.longitude > 1491652300  # the second vehicle is 2 m east of the first
        assert wait(gcs, "HEARTBEAT").autopilot == M.MAV_AUTOPILOT_PX4
        api.close(), gcs.close()


def test_timers_run_on_simulated_time_at_50x():
    """At --speed 50 the heartbeat is still 1 Hz and the offboard-loss failsafe still fires after
    COM_OF_LOSS_T = 1 s, both measured on the vehicle's own clock (time_boot_ms)."""
    (port,) = free_udp_ports(1)
    with SimProcess("--start-altitude", "5", "--speed", "50", "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        m = connect(port)
        for msg_id in (31, 32, 33, 36, 74, 83, 147, 24):
            command(m, 511, msg_id, -1)
        m.mav.set_attitude_target_send(0, 1, 1, 7, (1, 0, 0, 0), 0, 0, 0, 0.511)
        assert command(m, 176, 129, 6, 0) == 0
        t_sp = wait(m, "ATTITUDE").time_boot_ms  # no more setpoints from here on
        now, beats, lost_at = t_sp, [], None
        deadline = time.monotonic() + 10
        while now < t_sp + 6000 and time.monotonic() < deadline:
            msg = m.recv_match(type=["ATTITUDE", "HEARTBEAT", "STATUSTEXT"], blocking=True, timeout=0.2)
            if msg is None:
                continue
            if msg.get_type() == "ATTITUDE":
                now = msg.time_boot_ms
            elif msg.get_type() == "HEARTBEAT":
                beats.append(now)
                if lost_at is None and msg.custom_mode == 50593792:
                    lost_at = now
            elif "Failsafe" in msg.text:
                failsafe_at = now
        m.close()
    assert 1000 - 40 <= failsafe_at - t_sp <= 1000 + 40  # COM_OF_LOSS_T, to a couple of ATTITUDE periods
    assert lost_at is not None and lost_at - failsafe_at <= 40  # Hold reported at once
    regular = [b for b in beats if b > t_sp + 1500]  # skip the extra beats at the mode changes
    gaps = np.diff(regular)
    assert len(regular) >= 4 and np.all(np.abs(gaps - 1000) <= 20), regular


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_do_reposition_in_relative_alt_frame_over_udp(personality):
    """MAVProxy's `guided LAT LON 15`, as pymavlink sends it: COMMAND_INT DO_REPOSITION in
    GLOBAL_RELATIVE_ALT with the CHANGE_MODE flag reaches 15 m above home (not 15 m AMSL)."""
    (port,) = free_udp_ports(1)
    with SimProcess("--personality", personality, "--start-altitude", "5", "--speed", "10",
                    "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        m = connect(port)
        m.mav.command_long_send(1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0)
        home = wait(m, "HOME_POSITION")
        lat, lon = home.latitude + 500, home.longitude - 400  # about 5.6 m north, 3 m west
        m.mav.command_int_send(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_DO_REPOSITION, 0, 0,
                               -1, M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, 0, lat, lon, 15.0)
        assert wait(m, "COMMAND_ACK", 3, lambda a: a.command == M.MAV_CMD_DO_REPOSITION).result == 0
        there = wait(m, "GLOBAL_POSITION_INT", 10, lambda g: abs(g.relative_alt - 15000) < 200
                     and abs(g.lat - lat) < 30 and abs(g.lon - lon) < 30)
        assert there.alt == pytest.approx(home.altitude + 15000, abs=200)
        m.close()
