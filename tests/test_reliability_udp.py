"""`quadsitl sim` as a process on 127.0.0.1: signing with a pymavlink client, where the sockets bind,
bad configuration at start-up, and what a SIGTERM or SIGKILL leaves in the .tlog and the recording."""

from __future__ import annotations

import re
import shutil
import signal
import socket
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M
from test_sitl_udp import command, wait

from quadsitl.mavlink.signing import key_from_passphrase
from quadsitl.runtime.testing import SimProcess, free_udp_ports

pytestmark = pytest.mark.network
PASSPHRASE = "quadsitl test passphrase"


def signed_client(port: int, key: bytes | None):
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    m.mav = M.MAVLink(m, 255, 190)  # speak MAVLink 2 from the first frame (udpout starts in v1)
    m.mav.robust_parsing, m.first_byte, m.WIRE_PROTOCOL_VERSION = True, False, "2.0"
    if key is not None:
        m.setup_signing(key, sign_outgoing=True)  # no allow_unsigned callback: unsigned input is refused
    return m


def raw_frames(key: bytes | None, n: int, sysid: int = 250) -> list[bytes]:
    mav = M.MAVLink(None, sysid, 190)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing = key, True
        mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)
    out = []
    for _ in range(n):
        out.append(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0).pack(mav))
        mav.seq = (mav.seq + 1) % 256
    return out


def test_require_signing_with_a_pymavlink_client(tmp_path):
    """A client with the key is obeyed every time and reads only signed telemetry; unsigned,
    wrongly signed and replayed commands get no answer, and each is counted."""
    (port,) = free_udp_ports(1)
    key_file = tmp_path / "key.txt"
    key_file.write_text(PASSPHRASE + "\n")
    key = key_from_passphrase(PASSPHRASE)
    with SimProcess("--mavlink", f"udpin:127.0.0.1:{port}", "--signing-key", str(key_file), "--require-signing",
                    "--start-altitude", "5") as sim:
        assert "signing: required" in sim.wait_banner()
        m = signed_client(port, key)
        valid = 0
        for _ in range(30):
            assert command(m, M.MAV_CMD_REQUEST_MESSAGE, 148) == M.MAV_RESULT_ACCEPTED
            valid += 1
        wait(m, "ATTITUDE")
        spy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        spy.bind(("127.0.0.1", 0))
        captured = raw_frames(key, 10, sysid=251)
        forged = raw_frames(None, 10) + raw_frames(bytes(32), 10, sysid=252) + captured
        for buf in captured:  # first delivery is valid (10 more accepted), then replayed
            spy.sendto(buf, ("127.0.0.1", port))
            valid += 1
        time.sleep(0.2)
        for buf in forged:
            spy.sendto(buf, ("127.0.0.1", port))
        nv = {}
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and nv.get("REPLAYED") != 10:
            msg = m.recv_match(type="NAMED_VALUE_INT", blocking=True, timeout=1)
            if msg is not None:
                nv[msg.name] = msg.value
        spy.close()
        assert m.mav.signing.goodsig_count > 100 and m.mav.signing.badsig_count == 0
        assert m.mav.signing.reject_count == 0  # nothing unsigned reached the client
        m.close()
        assert sim.stop() == 0
    assert nv["UNSIGNED"] == 10 and nv["BAD_SIG"] == 10 and nv["REPLAYED"] == 10
    assert "10 UNSIGNED, 10 BAD_SIG, 10 REPLAYED" in sim.stderr
    accepted = int(re.search(r"(\d+) messages accepted", sim.stderr).group(1))
    assert accepted == valid  # every valid message accepted, nothing else


def _local_address(port: int) -> str | None:
    with open("/proc/net/udp") as f:
        lines = f.read().splitlines()[1:]
    for line in lines:
        local = line.split()[1]
        host, p = local.split(":")
        if int(p, 16) == port:
            return host
    return None


def _bindable(port: int) -> bool:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", port))  # fails if anything holds the port, on any address
        return True
    except OSError:
        return False
    finally:
        s.close()


def test_sockets_bind_loopback_unless_asked():
    instance = next(i for i in range(40, 90) if _bindable(18570 + i) and _bindable(14580 + i))
    (other,) = free_udp_ports(1)
    with SimProcess("--instance", str(instance), "--quiet", "--duration", "60") as sim:
        time.sleep(0.1)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and _local_address(18570 + instance) is None:
            time.sleep(0.1)
        assert _local_address(18570 + instance) == "0100007F"  # 127.0.0.1
        assert _local_address(14580 + instance) == "0100007F"
        sim.stop()
    with SimProcess("--mavlink", f"udpin:0.0.0.0:{other}", "--quiet", "--duration", "60") as sim:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and _local_address(other) is None:
            time.sleep(0.1)
        assert _local_address(other) == "00000000"  # every interface, because it was asked for
        sim.stop()


BAD_CONFIGS = {
    "unknown key": ("[params]\nSIM_MAS = 1.0\n", "SIM_MAS"),
    "wrong type": ("[params]\nSIM_MASS = \"heavy\"\n", "SIM_MASS"),
    "mass zero": ("[params]\nSIM_MASS = 0.0\n", "SIM_MASS"),
    "inertia negative": ("[params]\nSIM_IXX = -0.01\n", "SIM_IXX"),
    "gain NaN": ("[params]\nATT_ROLL_P = nan\n", "ATT_ROLL_P"),
    "top-level key": ("mass = 1\n", "mass"),
}


@pytest.mark.parametrize("case", sorted(BAD_CONFIGS))
def test_bad_airframe_stops_start_up_naming_the_key(tmp_path, case):
    text, key = BAD_CONFIGS[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    r = subprocess.run([sys.executable, "-m", "quadsitl", "sim", "--airframe", str(path), "--quiet"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and key in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len([x for x in r.stderr.splitlines() if x.strip()]) == 1


@pytest.mark.parametrize("rate", ["0", "-100", "nan"])
def test_bad_rate_stops_start_up(rate):
    r = subprocess.run([sys.executable, "-m", "quadsitl", "sim", "--rate", rate], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "--rate" in r.stderr and "Traceback" not in r.stderr


def _read_tlog(path) -> list:
    log = mavutil.mavlink_connection(str(path))
    out = []
    while (msg := log.recv_match()) is not None:
        if msg.get_type() != "BAD_DATA":
            out.append(msg)
    return out


def _fly_and_stop(tmp_path, sig, *extra):
    (port,) = free_udp_ports(1)
    path = tmp_path / "run.tlog"
    with SimProcess("--start-altitude", "5", "--tlog", str(path), "--mavlink", f"udpin:127.0.0.1:{port}",
                    *extra) as sim:
        sim.wait_banner()
        m = signed_client(port, None)
        assert command(m, M.MAV_CMD_REQUEST_MESSAGE, 148) == 0
        last_ms = 0
        deadline = time.monotonic() + 1.5  # fly for a while, reading telemetry
        while time.monotonic() < deadline:
            msg = m.recv_match(type="ATTITUDE", blocking=True, timeout=0.5)
            if msg is not None:
                last_ms = msg.time_boot_ms
        rc = sim.stop(sig)
        m.close()
    return path, sim, rc, last_ms


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_sigterm_leaves_a_complete_tlog_and_recording(tmp_path, sig):
    rrd = tmp_path / "run.rrd"
    path, sim, rc, last_ms = _fly_and_stop(tmp_path, sig, "--rerun", "save", str(rrd))
    assert rc == 0 and "Traceback" not in sim.stderr
    msgs = _read_tlog(path)
    accepted = int(re.search(r"(\d+) messages accepted", sim.stderr).group(1))
    sent = int(re.search(r"(\d+) sent", sim.stderr).group(1))
    assert len(msgs) == accepted + sent  # every message in and out, nothing lost at the stop
    assert max(x.time_boot_ms for x in msgs if x.get_type() == "ATTITUDE") >= last_ms
    rerun = shutil.which("rerun") or str(__import__("pathlib").Path(sys.executable).with_name("rerun"))
    r = subprocess.run([rerun, "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr


def test_sigkill_leaves_a_tlog_readable_to_its_last_whole_record(tmp_path):
    path, _sim, rc, last_ms = _fly_and_stop(tmp_path, signal.SIGKILL)
    assert rc == -signal.SIGKILL
    msgs = _read_tlog(path)
    times = [x.time_boot_ms for x in msgs if x.get_type() == "ATTITUDE"]
    assert times == sorted(times) and len(times) > 50
    assert max(times) >= last_ms - 500  # the log is flushed every 0.2 s of wall time


def test_a_failed_vehicle_is_contained_and_reset_over_udp():
    """`--count 2`: vehicle 1 is given divergent gains and a pitch step until the kernel stops it;
    it reports MAV_STATE_CRITICAL while vehicle 2 stays ACTIVE and both keep streaming; a reboot
    of vehicle 1 brings it back."""
    (port,) = free_udp_ports(1)
    with SimProcess("--count", "2", "--start-altitude", "5", "--mavlink", f"udpin:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        m = signed_client(port, None)
        m.mav.heartbeat_send(6, 8, 0, 0, 0)
        for name in ("ATT_PITCH_P", "ATT_PITCH_D"):
            m.mav.param_set_send(1, 1, name.encode(), 100.0, M.MAV_PARAM_TYPE_REAL32)
        q = (0.999048, 0.0, 0.043619, 0.0)  # pitch 5°
        m.mav.set_attitude_target_send(0, 1, 1, 0b111, q, 0, 0, 0, 0.5)
        m.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
        status: dict[int, int] = {}
        texts: list[str] = []
        attitudes = {1: 0, 2: 0}
        deadline = time.monotonic() + 10
        failed = lambda: status.get(1) == M.MAV_STATE_CRITICAL
        while time.monotonic() < deadline and not (failed() and min(attitudes.values()) > 50):
            msg = m.recv_match(type=["HEARTBEAT", "STATUSTEXT", "ATTITUDE"], blocking=True, timeout=0.5)
            if msg is None:
                continue
            if msg.get_type() == "HEARTBEAT":
                status[msg.get_srcSystem()] = msg.system_status
            elif msg.get_type() == "STATUSTEXT":
                texts.append(msg.text)
            elif status.get(1) == M.MAV_STATE_CRITICAL:
                attitudes[msg.get_srcSystem()] += 1  # streaming goes on after the failure
        assert status.get(1) == M.MAV_STATE_CRITICAL and status.get(2) == M.MAV_STATE_ACTIVE
        assert any(t.startswith("Vehicle stopped") for t in texts) and attitudes[1] > 50 and attitudes[2] > 50
        m.mav.command_long_send(1, 1, M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = wait(m, "COMMAND_ACK", 3.0, lambda a: a.command == M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN)
        assert ack.result == M.MAV_RESULT_ACCEPTED and ack.get_srcSystem() == 1
        back = wait(m, "HEARTBEAT", 3.0, lambda h: h.get_srcSystem() == 1 and h.system_status != M.MAV_STATE_CRITICAL)
        assert back.system_status == M.MAV_STATE_ACTIVE
        m.close()
        assert sim.stop() == 0
