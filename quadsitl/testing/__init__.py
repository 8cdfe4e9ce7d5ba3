"""quadsitl for users' own test suites: a simulator on free loopback ports, in this process.

    from quadsitl.testing import SimulatorThread

    with SimulatorThread(start_altitude=5, speed=10) as sim:
        conn = mavutil.mavlink_connection(sim.api_url)     # pymavlink, MAVProxy style URL
        ...                                               # fly it
        sim.wait_attitude(roll_deg=-10, tol_deg=1, within_s=3)   # simulated seconds

With pytest the `quadsitl_vehicle` fixture (installed with quadsitl, no conftest needed) gives the
same object; see docs/testing.md.
"""

from __future__ import annotations

import asyncio
import math
import socket
import threading
import time
from collections.abc import Callable

import numpy as np

from quadsitl.core.params import Config, airframe

__all__ = ["SimulatorThread", "WaitTimeout", "free_udp_port"]


class WaitTimeout(AssertionError):
    """A wait on the simulator did not succeed in the simulated time allowed."""


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class SimulatorThread:
    """A `quadsitl sim` in a background thread, sending to two free loopback ports.

    `api_url` / `gcs_url`: pymavlink-style URLs to listen on (`udpin:127.0.0.1:PORT`);
    `mavsdk_url`: the same for MAVSDK. Ground truth: `state()`, `sim_time`, `simulator`.
    """

    def __init__(self, *, start_altitude: float = 0.0, speed: float = 1.0, personality: str = "px4",
                 config: Config | str = "paper", rate_hz: float = 100.0, count: int = 1,
                 start_timeout_s: float = 60.0) -> None:
        from quadsitl.mavlink.endpoints import Endpoint
        from quadsitl.mavlink.protocol import Link
        from quadsitl.runtime.server import Server
        from quadsitl.autopilot.simulator import SimOptions, Simulator

        self.api_port = free_udp_port()
        self.gcs_port = free_udp_port()
        endpoints = [Endpoint("api", ("127.0.0.1", 0), ("127.0.0.1", self.api_port)),
                     Endpoint("gcs", ("127.0.0.1", 0), ("127.0.0.1", self.gcs_port))]
        cfg = airframe(config) if isinstance(config, str) else config
        opts = SimOptions(personality=personality, config=cfg, count=count, rate_hz=rate_hz,
                          start_altitude_m=start_altitude, epoch_s=time.time())
        self.simulator = Simulator(opts, [Link(ep.name, ep.remote) for ep in endpoints])
        self.speed = speed
        self._server = Server(self.simulator, endpoints, speed, log=lambda text: None)
        self._start_timeout_s = start_timeout_s
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._started = threading.Event()

    # --- life cycle ------------------------------------------------------------------------
    def start(self) -> SimulatorThread:
        from quadsitl.autopilot.simulator import warm_up

        warm_up()
        self._thread = threading.Thread(target=self._main, name="quadsitl-sim", daemon=True)
        self._thread.start()
        if not self._started.wait(self._start_timeout_s) or self._error:
            raise RuntimeError(f"quadsitl simulator did not start: {self._error!r}")
        return self

    def _main(self) -> None:
        async def main() -> None:
            self._loop = asyncio.get_running_loop()
            self._stop = asyncio.Event()
            task = asyncio.create_task(self._server.run(self._stop))
            await self._server.ready.wait()
            self._started.set()
            await task

        try:
            asyncio.run(main())
        except BaseException as exc:  # noqa: BLE001 - reported to the test thread
            self._error = exc
            self._started.set()

    def stop(self) -> None:
        if self._loop is not None and self._stop is not None and self._thread is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
            self._thread.join(timeout=10)

    def __enter__(self) -> SimulatorThread:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # --- where to connect ----------------------------------------------------------------------
    @property
    def api_url(self) -> str:
        return f"udpin:127.0.0.1:{self.api_port}"

    @property
    def gcs_url(self) -> str:
        return f"udpin:127.0.0.1:{self.gcs_port}"

    @property
    def mavsdk_url(self) -> str:
        return f"udpin://127.0.0.1:{self.api_port}"

    # --- ground truth ----------------------------------------------------------------------------
    @property
    def sim_time(self) -> float:
        """Simulated seconds since start."""
        return self.simulator.t

    def state(self, vehicle: int = 0) -> np.ndarray:
        """The true 12-state (x y z vx vy vz phi theta psi p q r, SI, NED) — a copy."""
        return self.simulator.fleet.state[vehicle].copy()

    def attitude_deg(self, vehicle: int = 0) -> tuple[float, float, float]:
        s = self.state(vehicle)
        return (math.degrees(s[6]), math.degrees(s[7]),
                math.degrees((s[8] + math.pi) % (2 * math.pi) - math.pi))

    # --- waits in simulated time ---------------------------------------------------------------
    def wait_until(self, condition: Callable[[], bool], within_s: float, what: str = "condition",
                   poll_s: float = 0.002) -> float:
        """Wait until condition() is true, for at most within_s of *simulated* time (and a wall-clock
        bound derived from the speed, so a stalled simulator cannot hang a test). Returns the
        simulated time at which it held; raises WaitTimeout otherwise."""
        t_end = self.sim_time + within_s
        wall_end = time.monotonic() + within_s / min(self.speed, 1000.0) * 3 + 5.0
        while True:
            if condition():
                return self.sim_time
            if self.sim_time >= t_end or time.monotonic() > wall_end:
                raise WaitTimeout(f"{what}: not reached within {within_s:g} s of simulated time")
            time.sleep(poll_s)

    def wait_sim_time(self, seconds: float) -> None:
        """Let `seconds` of simulated time pass."""
        t_end = self.sim_time + seconds
        self.wait_until(lambda: self.sim_time >= t_end, seconds + 1.0, "simulated time")

    def wait_attitude(self, roll_deg: float | None = None, pitch_deg: float | None = None,
                      yaw_deg: float | None = None, tol_deg: float = 1.0, within_s: float = 5.0,
                      hold_s: float = 0.0, vehicle: int = 0) -> float:
        """Wait until the true attitude is within tol_deg of every given angle (and stays so for
        hold_s), in at most within_s simulated seconds; returns when it first settled."""
        target = (roll_deg, pitch_deg, yaw_deg)

        def near() -> bool:
            now = self.attitude_deg(vehicle)
            return all(t is None or abs((a - t + 180) % 360 - 180) <= tol_deg
                       for a, t in zip(now, target))

        t0 = self.wait_until(near, within_s, f"attitude within {tol_deg}° of {target}")
        if hold_s > 0:
            end = t0 + hold_s
            while self.sim_time < end:
                if not near():
                    raise WaitTimeout(f"attitude left the ±{tol_deg}° band at t = {self.sim_time:.2f} s")
                time.sleep(0.002)
        return t0
