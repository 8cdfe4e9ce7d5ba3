"""MAVProxy 1.8.75 (console, default modules) on a GCS link: detects the vehicle, downloads every
parameter (FTP NAK → parameter protocol at once), changes mode, arms, disarms. MAVProxy reads its
commands from a pipe; the verdict comes from its output (as a user reads it)."""

from __future__ import annotations

import contextlib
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

from quadsitl.core.params import NAMES
from quadsitl.runtime.testing import SimProcess, free_udp_ports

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

    def output(self) -> str:
        """Everything MAVProxy has printed so far."""
        while not self.lines.empty():
            self.seen.append(self.lines.get())
        return "".join(self.seen)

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
    n_params = len(NAMES[personality])  # the personality's own names and the simulator's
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


def connected(mp: Console) -> None:
    """The vehicle detected and its parameters downloaded."""
    mp.expect(r"Detected vehicle 1:1|online system 1", 30)
    mp.expect(r"Received \d+ parameters", 20)


def armed_in_guided(mp: Console) -> None:
    """An ardupilot vehicle in GUIDED, armed."""
    mp.send("mode GUIDED")
    mp.expect(r"Mode GUIDED|GUIDED>", 15)
    mp.send("arm throttle")
    mp.expect(r"^ARMED", 15)


def test_mavproxy_ardupilot_takeoff_land_and_auto_disarm(tmp_path):
    """ArduCopter habits: GUIDED, arm, takeoff, `mode land` lands and disarms at touchdown (landing
    detected); armed again in GUIDED and left on the ground, DISARM_DELAY (10 s) disarms it."""
    (port,) = free_udp_ports(1)
    with SimProcess("--speed", "4", "--personality", "ardupilot", "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        sim.wait_banner()
        mp = Console(port, tmp_path)
        try:
            connected(mp)
            armed_in_guided(mp)
            mp.send("takeoff 3")
            mp.expect(r"Taking off to 3\.0 m", 10)
            time.sleep(8 / 4)  # 8 s of simulated time: up and holding
            mp.send("mode LAND")
            mp.expect(r"Landing detected", 30)
            mp.expect(r"Landed: disarmed|^DISARMED", 10)
            armed_in_guided(mp)
            t0 = time.monotonic()
            mp.expect(r"no takeoff within 10 s", 30)
            assert time.monotonic() - t0 >= 9.5 / 4  # not before DISARM_DELAY of simulated time
        finally:
            mp.close()


def _wait_position(m, cond, timeout: float):
    """The first GLOBAL_POSITION_INT from the pymavlink client m that satisfies cond, within timeout s."""
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        msg = m.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.2)
        if msg is not None:
            last = msg
            if cond(msg):
                return msg
    raise TimeoutError(f"the vehicle never got there; last {last}")


@contextlib.contextmanager
def ardupilot_with_api(tmp_path, speed: str):
    """An ardupilot simulator at --speed, MAVProxy connected on one link and pymavlink on another
    (which has seen a heartbeat); yields (MAVProxy console, pymavlink connection, HOME_POSITION)."""
    from pymavlink import mavutil

    mp_port, api_port = free_udp_ports(2)
    with SimProcess("--speed", speed, "--personality", "ardupilot", "--mavlink", f"udpout:127.0.0.1:{mp_port}",
                    "--mavlink", f"udpout:127.0.0.1:{api_port}") as sim:
        sim.wait_banner()
        api = mavutil.mavlink_connection(f"udpin:127.0.0.1:{api_port}", source_system=254, source_component=190)
        mp = Console(mp_port, tmp_path)
        try:
            assert api.wait_heartbeat(timeout=10) is not None
            api.mav.command_long_send(1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0)
            home = api.recv_match(type="HOME_POSITION", blocking=True, timeout=5)
            connected(mp)
            yield mp, api, home
        finally:
            mp.close()
            api.close()


def test_mavproxy_arducopter_guided_flight(tmp_path):
    """ArduCopter habits in MAVProxy: `mode guided`, `arm throttle`, `takeoff 10`, then `guided LAT LON
    15` (COMMAND_INT DO_REPOSITION in GLOBAL_RELATIVE_ALT) climbs to 15 m above home, and `velocity
    2 0 0` (type_mask 4039, FORCE_SET) flies; positions are read by pymavlink on a second link."""
    with ardupilot_with_api(tmp_path, "4") as (mp, api, home):
        armed_in_guided(mp)
        mp.send("takeoff 10")
        _wait_position(api, lambda g: g.relative_alt > 9800, 20)
        lat, lon = (home.latitude + 450) / 1e7, (home.longitude + 300) / 1e7  # 5 m N, 2.3 m E
        mp.send(f"guided {lat:.7f} {lon:.7f} 15")
        try:
            there = _wait_position(api, lambda g: abs(g.relative_alt - 15000) < 200
                                   and abs(g.lat - lat * 1e7) < 30 and abs(g.lon - lon * 1e7) < 30, 30)
        except TimeoutError as exc:
            raise TimeoutError(f"{exc}; MAVProxy said:\n{mp.output()[-3000:]}") from None
        assert there.alt == pytest.approx(home.altitude + 15000, abs=200)
        mp.send("velocity 2 0 0")
        _wait_position(api, lambda g: g.vx > 100, 10)  # cm/s: forward is north here
        assert "rejected" not in mp.output()

