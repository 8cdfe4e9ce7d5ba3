"""`bin/soak`: simulated flight for a long time as fast as the CPU allows (what `--speed max` runs),
reporting resident-memory growth and exact message counts.

The simulator is driven through the in-memory Loopback (the same MAVLink bytes as over UDP, without
sockets, so every count is exact and can be checked): a client flies OFFBOARD attitude setpoints at
50 Hz (a slow roll and yaw weave), sends one garbage datagram a second and one PARAM_REQUEST_READ
every 10 s. At the end, each stream's count must equal its rate × duration + 1 (the message at t = 0
counts: streams start at once; one more HEARTBEAT announces OFFBOARD), every setpoint must have been
accepted, and RSS growth after the first simulated minute is reported against the 5 % goal.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections import Counter

from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.mavlink.fastpack import frames_in
from quadsitl.mavlink.protocol import Link
from quadsitl.autopilot.loopback import Loopback
from quadsitl.core.attitude import quat_from_euler
from quadsitl.autopilot.simulator import SimOptions, Simulator
from quadsitl.autopilot.telemetry import DEFAULT_RATES_HZ

SETPOINT_HZ = 50
WARM_UP_S = 60.0
GOAL_PCT = 5.0


def rss_kib() -> int:
    with open(f"/proc/{os.getpid()}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


class _Counting:
    """A peer inbox that only counts (an hour of telemetry kept in a list would be the leak)."""

    def __init__(self) -> None:
        self.counts: Counter[str] = Counter()

    def extend(self, msgs) -> None:
        for m in msgs:
            self.counts[m.get_type()] += 1


def soak(duration_s: float, report_every_s: float = 600.0, out=sys.stdout) -> dict:
    sim = Simulator(SimOptions(start_altitude_m=5), [Link("api")])
    net = Loopback(sim)
    peer = net.peer(0)
    inbox = _Counting()
    peer.inbox = inbox  # Peer.deliver extends it
    v = sim.vehicles[0]
    ticks_per_sp = round(1 / (SETPOINT_HZ * sim.dt))
    total = round(duration_s / sim.dt)
    sent_sp = 0

    def send_setpoint() -> None:
        nonlocal sent_sp
        t = sim.t
        q = quat_from_euler(math.radians(5) * math.sin(0.2 * t), 0.0, math.radians(20) * math.sin(0.05 * t))
        peer.send(M.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, q, 0, 0, 0, 0.5))
        sent_sp += 1

    send_setpoint()
    peer.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0))
    assert v.mode.name == "OFFBOARD", v.mode.name
    rss0 = rss_warm = rss_kib()
    peak = rss0
    wall0 = time.perf_counter()
    next_report = report_every_s
    for k in range(1, total + 1):
        net.runner.step()
        if k % ticks_per_sp == 0 and k < total:
            send_setpoint()
        if k % round(1 / sim.dt) == 0:
            peer.send_bytes(b"\xfd\x09garbage!" + k.to_bytes(4, "little"))
        if k % round(10 / sim.dt) == 0:
            peer.send(M.MAVLink_param_request_read_message(1, 1, b"ATT_ROLL_P", -1))
        if k == round(WARM_UP_S / sim.dt):
            rss_warm = rss_kib()
        if k % 1000 == 0:
            peak = max(peak, rss_kib())
        if sim.t >= next_report:
            next_report += report_every_s
            print(f"  t = {sim.t:7.0f} s  RSS {rss_kib() / 1024:7.1f} MiB  {v.mode.name}", file=out, flush=True)
    wall = time.perf_counter() - wall0
    rss1 = rss_kib()
    base = rss_warm if duration_s > WARM_UP_S else rss0
    growth = 100.0 * (rss1 - base) / base
    expected = {M.mavlink_map[mid].msgname: round(duration_s * hz) + 1 for mid, hz in DEFAULT_RATES_HZ.items()}
    expected["HEARTBEAT"] += 1  # the extra one announcing the switch to OFFBOARD
    counts = dict(inbox.counts)
    mismatched = {k: (counts.get(k, 0), n) for k, n in expected.items() if counts.get(k, 0) != n}
    result = {
        "simulated_s": sim.t, "wall_s": wall, "ticks": sim.counters.ticks, "real_time_factor": sim.t / wall,
        "rss_start_kib": rss0, "rss_after_warm_up_kib": rss_warm, "rss_end_kib": rss1, "rss_peak_kib": peak,
        "rss_growth_pct": growth, "setpoints_sent": sent_sp, "setpoints_accepted": v.setpoints_accepted,
        "setpoints_rejected": v.setpoints_rejected, "mode": v.mode.name,
        "received": counts, "expected_streams": expected, "stream_mismatches": mismatched,
        "rejected_input": {k: n for k, n in sim.health.counts().items() if n},
        "tx_messages": sim.links[0].stats.tx_messages, "rx_messages": sim.links[0].stats.rx_messages,
    }
    result["ok"] = (not mismatched and v.setpoints_accepted == sent_sp and v.mode.name == "OFFBOARD"
                    and growth <= GOAL_PCT)
    return result


def soak_udp(duration_s: float, out=sys.stdout) -> dict:
    """The real `quadsitl sim --speed max --duration S` as a process, hovering, sending to a client
    socket on 127.0.0.1 that counts every message by type; RSS is the process's, sampled twice a
    wall second, with the baseline taken once the telemetry says the first simulated minute is over."""
    import re
    import socket
    import threading

    from quadsitl.runtime.testing import SimProcess, free_udp_ports

    (port,) = free_udp_ports(1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(0.2)
    counts: Counter[str] = Counter()
    state = {"t_ms": 0, "running": True}
    names = {msg_id: cls.msgname for msg_id, cls in M.mavlink_map.items()}

    def receive() -> None:
        # Frames are checked (checksum, known message) and counted from their headers: pymavlink's
        # parser, a message object per frame, cannot keep up with --speed max on this machine.
        while state["running"]:
            try:
                data = sock.recv(65536)
            except TimeoutError:
                continue
            frames, bad = frames_in(data)
            for _, msg_id, payload in frames:
                counts[names[msg_id]] += 1
                if msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
                    state["t_ms"] = int.from_bytes((payload + bytes(4))[:4], "little")
            if bad:
                counts["BAD_DATA"] += 1

    reader = threading.Thread(target=receive, daemon=True)
    reader.start()
    samples: list[tuple[int, int]] = []  # (simulated ms, RSS KiB)
    wall0 = time.perf_counter()
    with SimProcess("--speed", "max", "--duration", f"{duration_s:g}", "--start-altitude", "5",
                    "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        while sim.proc.poll() is None and time.perf_counter() - wall0 < 4 * duration_s + 120:
            try:
                with open(f"/proc/{sim.proc.pid}/status") as f:
                    rss = next(int(x.split()[1]) for x in f if x.startswith("VmRSS:"))
                samples.append((state["t_ms"], rss))
            except (OSError, StopIteration):
                pass
            time.sleep(0.5)
        sim.stop()
    wall = time.perf_counter() - wall0
    time.sleep(0.5)  # the last datagrams
    state["running"] = False
    reader.join(timeout=5)
    sock.close()
    sent = int(re.search(r"(\d+) sent", sim.stderr).group(1)) if " sent" in sim.stderr else -1
    warm = [r for t, r in samples if t >= WARM_UP_S * 1e3] or [r for _, r in samples]
    base, end = (warm[0], warm[-1]) if warm else (0, 0)
    expected = {M.mavlink_map[mid].msgname: round(duration_s * hz) + 1 for mid, hz in DEFAULT_RATES_HZ.items()}
    expected["HEARTBEAT"] += 1  # the start-up announcement
    got = dict(counts)
    mismatched = {k: (got.get(k, 0), n) for k, n in expected.items() if got.get(k, 0) != n}
    growth = 100.0 * (end - base) / base if base else float("nan")
    return {"simulated_s": duration_s, "wall_s": wall, "received": got, "expected_streams": expected,
            "stream_mismatches": mismatched, "sent_by_simulator": sent, "received_total": sum(got.values()),
            "rss_after_warm_up_kib": base, "rss_end_kib": end, "rss_peak_kib": max((r for _, r in samples), default=0),
            "rss_growth_pct": growth,
            "ok": not mismatched and sent == sum(got.values()) and growth <= GOAL_PCT}


def report_udp(r: dict, out=sys.stdout) -> None:
    print(f"quadsitl sim --speed max: {r['simulated_s']:.0f} s simulated in {r['wall_s']:.1f} s wall "
          f"({r['simulated_s'] / r['wall_s']:.0f}× real time)", file=out)
    print(f"RSS of the process: {r['rss_after_warm_up_kib'] / 1024:.1f} MiB after the first simulated minute, "
          f"{r['rss_end_kib'] / 1024:.1f} MiB at the end, peak {r['rss_peak_kib'] / 1024:.1f} MiB: growth "
          f"{r['rss_growth_pct']:+.2f} % (goal ≤ {GOAL_PCT:g} %)", file=out)
    print(f"messages: {r['sent_by_simulator']} sent by the simulator, {r['received_total']} received", file=out)
    for name in sorted(r["received"]):
        exp = r["expected_streams"].get(name)
        mark = "" if exp is None else (" = expected" if r["received"][name] == exp else f" ≠ expected {exp}")
        print(f"  {name:<24} {r['received'][name]:>9}{mark}", file=out)
    print("soak: OK" if r["ok"] else "soak: FAILED", file=out)


def report(r: dict, out=sys.stdout) -> None:
    print(f"simulated {r['simulated_s']:.0f} s in {r['wall_s']:.1f} s wall ({r['real_time_factor']:.0f}× real time), "
          f"{r['ticks']} ticks", file=out)
    print(f"RSS: start {r['rss_start_kib'] / 1024:.1f} MiB, after warm-up {r['rss_after_warm_up_kib'] / 1024:.1f} MiB, "
          f"end {r['rss_end_kib'] / 1024:.1f} MiB, peak {r['rss_peak_kib'] / 1024:.1f} MiB: growth "
          f"{r['rss_growth_pct']:+.2f} % (goal ≤ {GOAL_PCT:g} %)", file=out)
    print(f"setpoints: {r['setpoints_sent']} sent, {r['setpoints_accepted']} accepted, {r['setpoints_rejected']} "
          f"rejected; mode at the end {r['mode']}", file=out)
    print(f"messages: {r['tx_messages']} sent by the simulator, {r['rx_messages']} accepted; rejected input "
          f"{r['rejected_input']}", file=out)
    for name in sorted(r["received"]):
        exp = r["expected_streams"].get(name)
        mark = "" if exp is None else (" = expected" if r["received"][name] == exp else f" ≠ expected {exp}")
        print(f"  {name:<24} {r['received'][name]:>9}{mark}", file=out)
    print("soak: OK" if r["ok"] else "soak: FAILED", file=out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bin/soak", description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=60.0, help="simulated minutes (default 60)")
    p.add_argument("--udp", action="store_true",
                   help="run the real `quadsitl sim --speed max` process, hovering, and count what reaches "
                        "a client socket on 127.0.0.1 (instead of flying offboard in memory)")
    args = p.parse_args(argv)
    if not args.minutes > 0:
        p.error("--minutes must be > 0")
    if args.udp:
        print(f"soak: quadsitl sim --speed max over UDP, {args.minutes:g} simulated minutes", flush=True)
        r = soak_udp(args.minutes * 60.0)
        report_udp(r)
        return 0 if r["ok"] else 1
    print(f"soak: {args.minutes:g} simulated minutes at full speed", flush=True)
    r = soak(args.minutes * 60.0, report_every_s=min(600.0, args.minutes * 15.0))
    report(r)
    return 0 if r["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
