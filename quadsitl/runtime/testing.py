"""Helpers for tests and benchmarks that run `quadsitl sim` as a real process on loopback ports.

Every wait here is bounded; every process started here is terminated and reaped by its owner.
"""

from __future__ import annotations

import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path


def free_udp_ports(n: int) -> list[int]:
    """n distinct UDP ports that were free on 127.0.0.1 a moment ago."""
    socks, ports = [], []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
            ports.append(s.getsockname()[1])
    finally:
        for s in socks:
            s.close()
    return ports


class SimProcess:
    """`quadsitl sim ARGS` in a subprocess; use as a context manager.

    `wait_banner()` returns once the start-up banner has been printed (it is printed once the
    sockets are bound), or raises after `timeout` seconds; `read_until(text)` then reads on to a
    later line of stdout (the flight events) containing text.
    """

    def __init__(self, *args: str, cwd: str | Path | None = None) -> None:
        self.args = [sys.executable, "-m", "quadsitl", "sim", *args]
        self.cwd = cwd
        self.proc: subprocess.Popen | None = None
        self.banner = ""
        self.stderr = ""
        self._lines: queue.Queue[str] | None = None

    def __enter__(self) -> SimProcess:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(self.args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, cwd=self.cwd, env=env)
        return self

    def read_until(self, text: str, timeout: float = 10.0) -> list[str]:
        """The stdout lines read from here up to and including the next one containing text."""
        assert self.proc is not None and self.proc.stdout is not None
        if self._lines is None:  # one reader for the process's life: the pipe never fills up
            self._lines = queue.Queue()
            threading.Thread(target=lambda: [self._lines.put(x) for x in self.proc.stdout], daemon=True).start()
        deadline = time.monotonic() + timeout
        got = []
        while time.monotonic() < deadline:
            try:
                line = self._lines.get(timeout=0.1)
            except queue.Empty:
                if self.proc.poll() is not None and self._lines.empty():
                    raise RuntimeError(f"sim exited early: {self.proc.stderr.read()}") from None
                continue
            got.append(line)
            if text in line:
                return got
        raise TimeoutError(f"no line with {text!r} from quadsitl sim within {timeout:g} s")

    def wait_banner(self, timeout: float = 30.0) -> str:
        self.banner = "".join(self.read_until("Ctrl-C stops", timeout))
        return self.banner

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 10.0) -> int:
        """Signal the process, wait for it (killing it after timeout s) and collect its stderr."""
        assert self.proc is not None
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.stderr += self.proc.stderr.read() if self.proc.stderr else ""
        return self.proc.returncode

    def __exit__(self, *exc) -> None:
        if self.proc is not None and self.proc.returncode is None:
            self.stop()
