"""MAVProxy 1.8.75 (console, default modules) on a GCS link: detects the vehicle, downloads every
parameter (FTP NAK → parameter protocol at once), changes mode, arms, disarms. MAVProxy reads its
commands from a pipe; the verdict comes from its output (MAVLINK_CLIENTS.md §6.2)."""

from __future__ import annotations

import os
import queue
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from quadsitl.core.params import PARAMS
from quadsitl.sitl.testing import SimProcess, free_udp_ports

pytestmark = [pytest.mark.network, pytest.mark.clients]
MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).with_name("mavproxy.py"))
if not Path(MAVPROXY).exists():
    pytest.skip("MAVProxy is not installed (the test extra installs it)", allow_module_level=True)


class Console:
    """MAVProxy with its stdin on a pipe and its stdout read line by line by a thread."""

    def __init__(self, port: int, cwd: Path) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, MAVPROXY, f"--master=udpin:127.0.0.1:{port}", "--no-state"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=cwd,
            env=dict(os.environ, PYTHONUNBUFFERED="1", HOME=str(cwd)))
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=lambda: [self.lines.put(x) for x in self.proc.stdout], daemon=True).start()

    def send(self, line: str) -> None:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout: float) -> str:
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            self.seen.append(line)
            if rx.search(line):
                return line
        raise TimeoutError(f"MAVProxy never printed /{pattern}/; output:\n{''.join(self.seen[-60:])}")

    def close(self) -> None:
        """EOF on stdin ends MAVProxy (it ignores SIGTERM for a long while); kill it if it lingers."""
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


# MAVProxy 1.8.75's `mode NAME` passes pymavlink's px4_map tuple where a number is expected, so with a
# PX4 vehicle it fails inside MAVProxy ("required argument is not a float") before sending anything;
# there the mode change goes through MAVProxy's `long` command, as DO_SET_MODE(129, 3, 0) = POSCTL.
MODE_CHANGE = {
    "px4": ("long DO_SET_MODE 129 3 0", r"Mode POSCTL|POSCTL>"),
    "ardupilot": ("mode GUIDED", r"Mode GUIDED|GUIDED>"),
}


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_mavproxy_detects_downloads_params_changes_mode_arms_disarms(tmp_path, personality):
    (port,) = free_udp_ports(1)
    n_params = len(PARAMS) + (personality == "ardupilot")  # + GUID_OPTIONS
    with SimProcess("--speed", "2", "--personality", personality, "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        mp = Console(port, tmp_path)
        try:
            mp.expect(r"Detected vehicle 1:1|online system 1", 30)
            t0 = time.monotonic()
            got = mp.expect(r"Received \d+ parameters", 20)
            assert int(re.search(r"Received (\d+) parameters", got).group(1)) == n_params
            assert time.monotonic() - t0 < 8  # FTP answered at once: no 12 s of retries
            command, pattern = MODE_CHANGE[personality]
            mp.send(command)
            mp.expect(pattern, 15)
            mp.send("arm throttle")
            mp.expect(r"^ARMED", 15)
            mp.send("disarm")
            mp.expect(r"^DISARMED", 15)
        finally:
            mp.close()


def test_mavproxy_ardupilot_takeoff_land_and_auto_disarm(tmp_path):
    """ArduCopter habits: GUIDED, arm, takeoff, `mode land` lands and disarms at touchdown (landing
    detected); armed again in GUIDED and left on the ground, DISARM_DELAY (10 s) disarms it."""
    (port,) = free_udp_ports(1)
    with SimProcess("--speed", "4", "--personality", "ardupilot", "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        mp = Console(port, tmp_path)
        try:
            mp.expect(r"Detected vehicle 1:1|online system 1", 30)
            mp.expect(r"Received \d+ parameters", 20)
            mp.send("mode GUIDED")
            mp.expect(r"Mode GUIDED|GUIDED>", 15)
            mp.send("arm throttle")
            mp.expect(r"^ARMED", 15)
            mp.send("takeoff 3")
            mp.expect(r"Taking off to 3\.0 m", 10)
            time.sleep(8 / 4)  # 8 s of simulated time: up and holding
            mp.send("mode LAND")
            mp.expect(r"Landing detected", 30)
            mp.expect(r"Landed: disarmed|^DISARMED", 10)
            mp.send("mode GUIDED")
            mp.expect(r"Mode GUIDED|GUIDED>", 15)
            mp.send("arm throttle")
            mp.expect(r"^ARMED", 15)
            t0 = time.monotonic()
            mp.expect(r"no takeoff within 10 s", 30)
            assert time.monotonic() - t0 >= 9.5 / 4  # not before DISARM_DELAY of simulated time
        finally:
            mp.close()
