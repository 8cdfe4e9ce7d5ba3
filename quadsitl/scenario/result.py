"""What an offline run produces: time histories of one vehicle, in SI units, one row per step."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadsitl.core.record import STATE_NAMES


@dataclass
class RunResult:
    """Histories of one vehicle over steps k = 0..K (t = k·dt).

    Row k of `state` is the state at t_k, before step k → k+1 (docs/conventions.md, Offline output files).
    Row k of `commands`, `inputs`, `rotor_speeds` and `pid` is what the controller and actuators
    produced from state k, i.e. what acted over [t_k, t_{k+1}); the last row repeats the one before.
    """

    name: str
    dt: float
    t: np.ndarray  # (K+1,) s
    state: np.ndarray  # (K+1, 12): x y z vx vy vz (m, m/s, NED) phi theta psi (rad) p q r (rad/s)
    commands: np.ndarray  # (K+1, 4): phi_cmd, theta_cmd, psi_cmd (rad), zdot_cmd (m/s)
    inputs: np.ndarray  # (K+1, 4): T (N), M1, M2, M3 (N·m) applied to the rigid body
    rotor_speeds: np.ndarray  # (K+1, 4): Ω1..Ω4 (rad/s)
    pid: np.ndarray  # (K+1, 12): P, I, D terms of roll, pitch, yaw, zvel (N·m or N)
    status: str = "ok"
    integrator: str = "euler"
    airframe: str = "paper"
    metrics: dict[str, Any] = field(default_factory=dict)
    # With the sensors and the filter: the estimate of the twelve states (K+1, 12), its quaternion
    # (K+1, 4: w, x, y, z); None with the truth.
    estimate: np.ndarray | None = None
    estimate_q: np.ndarray | None = None
    # The filter's σ of its fifteen error states (K+1, 15: attitude, velocity, position, gyro and
    # accelerometer biases; estimation/ekf.py), √ of its covariance's diagonal.
    estimate_sigma: np.ndarray | None = None
    # The filter's bias estimates and the sensors' true biases (K+1, 6 each: gyro x y z in rad/s,
    # accelerometer x y z in m/s², body axes).
    bias_estimate: np.ndarray | None = None
    bias_true: np.ndarray | None = None

    def column(self, name: str) -> np.ndarray:
        return self.state[:, STATE_NAMES.index(name)]
