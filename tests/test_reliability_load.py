"""Load: while a vehicle flies offboard at --speed 1, a flood of ≥ 10,000 datagrams/s of mixed valid
and invalid traffic over loopback. No crash, memory bounded, telemetry at its nominal rate, and every
valid setpoint in force at the physics step right after its arrival (checked against the .tlog,
where the simulator writes each arrival and each ATTITUDE_TARGET in the order they happened)."""

from __future__ import annotations

import math
import os
import random
import re
import socket
import time

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M
from test_reliability_udp import signed_client
from test_sitl_udp import command, wait

from quadsitl.runtime.testing import SimProcess, free_udp_ports

pytestmark = pytest.mark.network
FLOOD_S = 3.0
BATCH = 100  # datagrams per 10 ms: 10,000/s
VALID_EVERY = 10  # one datagram in ten is a valid setpoint
Q = (1.0, 0.0, 0.0, 0.0)


def rss_kib(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS")


def setpoint(mav, thrust, target=(1, 1)):
    buf = M.MAVLink_set_attitude_target_message(0, *target, 0b111, Q, 0, 0, 0, thrust).pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return buf


def garbage(rng: random.Random, mav) -> list[bytes]:
    good = setpoint(mav, 0.5)
    crc = bytearray(good)
    crc[-2] ^= 0x55
    return [rng.randbytes(rng.randint(1, 60)), bytes(crc), good[:-4], setpoint(mav, math.nan),
            setpoint(mav, 1.5), setpoint(mav, 0.5, target=(9, 1)),
            M.MAVLink_param_set_message(1, 1, b"SIM_MASS", -1.0, 9).pack(mav)]


def thrust_of(k: int) -> float:
    return float(np.float32(0.45 + 0.1 * ((k * 7919) % 1000) / 1000))


def valid_setpoint(msg) -> bool:
    return msg.target_system in (0, 1) and msg.target_component in (0, 1) and 0.0 <= msg.thrust <= 1.0


@pytest.mark.exclusive
def test_flood_while_flying(tmp_path):
    (port,) = free_udp_ports(1)
    tlog = tmp_path / "load.tlog"
    with SimProcess("--start-altitude", "5", "--mavlink", f"udpin:127.0.0.1:{port}", "--tlog", str(tlog)) as sim:
        sim.wait_banner()
        m = signed_client(port, None)
        m.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
        m.mav.set_attitude_target_send(0, 1, 1, 0b111, Q, 0, 0, 0, 0.5)
        assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE_TARGET, 10000) == 0
        m.mav.set_attitude_target_send(0, 1, 1, 0b111, Q, 0, 0, 0, 0.5)
        assert command(m, M.MAV_CMD_DO_SET_MODE, 1, 6) == 0
        wait(m, "ATTITUDE")
        rss_before = rss_kib(sim.proc.pid)

        flood = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        fmav = M.MAVLink(None, 254, 190)
        rng = random.Random(6)
        junk = [g for _ in range(60) for g in garbage(rng, fmav)]
        sent = valid = 0
        attitudes: list[int] = []
        start = time.monotonic()
        next_batch = start
        while time.monotonic() - start < FLOOD_S:
            for i in range(BATCH):
                if i % VALID_EVERY == 0:
                    buf = setpoint(fmav, thrust_of(valid))
                    valid += 1
                else:
                    buf = junk[(sent + i) % len(junk)]
                flood.sendto(buf, ("127.0.0.1", port))
            sent += BATCH
            while (msg := m.recv_match(type="ATTITUDE", blocking=False)) is not None:
                attitudes.append(msg.time_boot_ms)
            next_batch += 0.01
            time.sleep(max(0.0, next_batch - time.monotonic()))
        wall = time.monotonic() - start
        deadline = time.monotonic() + 0.5
        while time.monotonic() < deadline:
            msg = m.recv_match(type="ATTITUDE", blocking=True, timeout=0.1)
            if msg is not None:
                attitudes.append(msg.time_boot_ms)
        rss_after = rss_kib(sim.proc.pid)
        flood.close()
        m.close()
        assert sim.proc.poll() is None, "the simulator died under load"
        assert sim.stop() == 0
    assert sent / wall >= 10_000 * 0.95
    # telemetry: 50 Hz of simulated time, none missing, and simulated time kept up with the wall
    span = [t for t in attitudes if attitudes[0] + 200 <= t <= attitudes[-1] - 200]
    expected = (span[-1] - span[0]) / 20 + 1
    assert abs(len(span) - expected) <= 0.05 * expected
    assert (attitudes[-1] - attitudes[0]) / 1000 >= 0.95 * wall
    assert rss_after - rss_before < 20_000, (rss_before, rss_after)  # KiB
    # every valid setpoint arrived, was accepted, and was the one in force at the next step
    log = mavutil.mavlink_connection(str(tlog))
    current, checked, arrived, mismatches = None, 0, 0, []
    while (msg := log.recv_match()) is not None:
        kind = msg.get_type()
        if kind == "SET_ATTITUDE_TARGET" and msg.get_srcSystem() == 254 and valid_setpoint(msg):
            current = msg.thrust
            arrived += 1
        elif kind == "ATTITUDE_TARGET" and current is not None and arrived < valid:
            checked += 1
            if abs(msg.thrust - current) > 1e-6:
                mismatches.append((msg.time_boot_ms, msg.thrust, current))
    assert arrived == valid and checked >= 0.9 * 100 * FLOOD_S
    assert not mismatches, mismatches[:5]
    counts = {k: int(n) for n, k in re.findall(r"(\d+) ([A-Z_]+)", sim.stderr.split("rejected input:")[1])}
    assert counts["BAD_CRC"] > 0 and counts["SP_REJECT"] > 0 and counts["WRONG_TGT"] > 0
    print(f"flood {sent / wall:.0f} datagrams/s for {wall:.1f} s; {valid} valid setpoints, {checked} steps checked; "
          f"ATTITUDE {len(span)} vs {expected:.0f} expected; RSS {rss_before} → {rss_after} KiB; "
          f"{os.cpu_count()} cores")
