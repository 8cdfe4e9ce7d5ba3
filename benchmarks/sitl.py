"""The SITL server measured from outside, as a user runs it: `quadsitl sim` as a subprocess sending
its telemetry to a loopback port the bench listens on. Every wait is bounded; the process is always
stopped (SIGINT, then SIGTERM, then SIGKILL)."""

from __future__ import annotations

import os
import re
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

from quadsitl.mavlink.fastpack import frames_in

ROOT = Path(__file__).resolve().parents[1]
ATTITUDE = 30
STARTUP_S = 20.0


def available() -> str | None:
    """None if this checkout has `quadsitl sim`, else why not."""
    try:
        import importlib.util

        if importlib.util.find_spec("quadsitl.runtime.cli") is None:
            return "not available (quadsitl sim is not built in this version)"
    except ModuleNotFoundError:
        return "not available (quadsitl sim is not built in this version)"
    return None


def _free_udp_port() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.2)
    return s


def _start(args: list[str], port: int, second: int) -> subprocess.Popen:
    # Two links, as the defaults (GCS and API): the bench reads the first; the second socket is
    # bound but never read, so its datagrams are simply dropped once its buffer is full.
    cmd = [sys.executable, "-m", "quadsitl", "sim", "--quiet",
           "--mavlink", f"udpout:127.0.0.1:{port}", "--mavlink", f"udpout:127.0.0.1:{second}", *args]
    return subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True)


def _stop(proc: subprocess.Popen) -> str:
    for sig, wait in ((signal.SIGINT, 5.0), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
        if proc.poll() is not None:
            break
        proc.send_signal(sig)
        try:
            proc.wait(wait)
        except subprocess.TimeoutExpired:
            continue
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    lines = err.strip().splitlines()
    stopped = [line for line in lines if "stopped at" in line]  # the exit report's first line
    return (stopped or lines or [""])[-1]


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _attitudes(sock: socket.socket, until: float):
    """(wall time, system id, time_boot_ms) of each MAVLink 2 ATTITUDE received before `until`."""
    while time.monotonic() < until:
        try:
            data = sock.recv(65536)
        except TimeoutError:
            continue
        now = time.monotonic()
        for sysid, msg_id, payload in frames_in(data)[0]:  # a datagram may carry several frames
            if msg_id == ATTITUDE:
                # MAVLink 2 drops trailing zero bytes of a payload: pad before reading time_boot_ms.
                yield now, sysid, struct.unpack_from("<I", payload + bytes(4))[0]


def speed_max_factor(window_s: float = 3.0) -> dict:
    """Simulated seconds per wall-clock second of `quadsitl sim --speed max`, one vehicle, measured
    from its first ATTITUDE on (start-up and compilation before it: `startup_s`)."""
    sock, other = _free_udp_port(), _free_udp_port()
    started = time.monotonic()
    proc = _start(["--speed", "max", "--start-altitude", "5"], sock.getsockname()[1],
                  other.getsockname()[1])
    try:
        first = None
        last = None
        deadline = time.monotonic() + STARTUP_S
        for now, _, tb in _attitudes(sock, deadline):
            if first is None:
                first = (now, tb)
            last = (now, tb)
            if now - first[0] >= window_s:
                break
        if first is None or last is None or last[0] <= first[0]:
            return {"status": "not available (no ATTITUDE received in "
                              f"{STARTUP_S:.0f} s: {_stop(proc) or 'no error output'})"}
        value = (last[1] - first[1]) / 1000.0 / (last[0] - first[0])
        return {"status": "ok", "value": value, "startup_s": first[0] - started,
                "simulator_report": _stop(proc)}
    finally:
        _stop(proc)
        sock.close()
        other.close()


def realtime_core_fraction(count: int = 250, window_s: float = 5.0) -> dict:
    """CPU of one `quadsitl sim --count N` process at real time, as a fraction of one core."""
    sock, other = _free_udp_port(), _free_udp_port()
    started = time.monotonic()
    proc = _start(["--count", str(count), "--start-altitude", "5"], sock.getsockname()[1],
                  other.getsockname()[1])
    try:
        seen: set[int] = set()
        deadline = time.monotonic() + STARTUP_S
        first = None
        for now, sysid, _ in _attitudes(sock, deadline):
            first = now if first is None else first
            seen.add(sysid)
            if len(seen) >= count:
                break
        if not seen:
            return {"status": "not available (no ATTITUDE received in "
                              f"{STARTUP_S:.0f} s: {_stop(proc) or 'no error output'})"}
        c0, w0 = _cpu_s(proc.pid), time.monotonic()
        for _, sysid, _ in _attitudes(sock, w0 + window_s):
            seen.add(sysid)
        c1, w1 = _cpu_s(proc.pid), time.monotonic()
        report = _stop(proc)
        out = {"status": "ok", "value": (c1 - c0) / (w1 - w0), "vehicles_seen": len(seen),
               "startup_s": first - started, "simulator_report": report}
        for key, pattern in (("ticks", r"(\d+) ticks"), ("late_ticks", r"(\d+) late ticks")):
            found = re.search(pattern, report)
            if found:
                out[key] = int(found.group(1))
        found = re.search(r"median lateness ([\d.]+) ms", report)  # the server's own histogram
        if found:
            out["median_lateness_ms"] = float(found.group(1))
        return out
    except FileNotFoundError:
        return {"status": f"not available (the simulator exited: {_stop(proc)})"}
    finally:
        _stop(proc)
        sock.close()
        other.close()
