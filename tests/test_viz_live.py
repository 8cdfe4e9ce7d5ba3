"""`--rerun connect` to a real rerun server (the rerun CLI, headless, saving what it receives)."""

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from quadsitl.viz import readback

pytestmark = pytest.mark.network


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_listening(port: int, timeout_s: float = 20.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise TimeoutError(f"rerun server not listening on {port}")


def test_scenario_streams_to_a_running_viewer_server(tmp_path):
    rerun = Path(sys.executable).with_name("rerun")
    port = _free_tcp_port()
    received = tmp_path / "received.rrd"
    server = subprocess.Popen([str(rerun), "--bind", "127.0.0.1", "--port", str(port),
                               "--save", str(received)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_listening(port)
        r = subprocess.run([sys.executable, "-m", "quadsitl", "scenario", "paper", "--out",
                            str(tmp_path / "out"), "--no-figure", "--rerun", "connect",
                            f"rerun+http://127.0.0.1:{port}/proxy"],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        assert "no rerun viewer" not in r.stderr
    finally:
        server.send_signal(signal.SIGINT)  # the server flushes the file on Ctrl-C
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait(timeout=10)
    t_live, roll_live = readback.series(received, "plots/roll/actual")
    t_file, roll_file = readback.series(tmp_path / "out" / "recording.rrd", "plots/roll/actual")
    assert len(t_live) == 201
    assert np.array_equal(roll_live, roll_file)
