"""RotorPy 3 `simulate()` on a scenario comparable to the paper's: 2 s at 100 Hz, hovering at 5 m,
then at t = 0 a step of the reference (0.5 m north, 10° yaw), with its SE(3) controller, IMU and
motion-capture models and RK45 integration (its defaults). Only the rate is taken from it."""

from __future__ import annotations

import time

import numpy as np

T_FINAL = 2.0
T_STEP = 0.01


def available() -> str | None:
    """None if RotorPy is importable, else why not."""
    try:
        import rotorpy  # noqa: F401
    except Exception as exc:  # an extra: missing, or broken by its own deps
        return f"not available ({type(exc).__name__}: {exc}; pip install -e '.[bench]')"
    return None


class _StepTraj:
    """Hover at x0 until t = 0, then hold x0 + dx with yaw ψ1: a step reference."""

    def __init__(self, x0, dx, yaw):
        self.x = np.asarray(x0, float) + np.asarray(dx, float)
        self.yaw = yaw

    def update(self, t):
        z = np.zeros(3)
        return {"x": self.x, "x_dot": z, "x_ddot": z, "x_dddot": z, "x_ddddot": z,
                "yaw": self.yaw, "yaw_dot": 0.0, "yaw_ddot": 0.0}


def steps_per_s() -> float:
    """One run of the scenario; simulated steps per wall-clock second."""
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.estimators.nullestimator import NullEstimator
    from rotorpy.sensors.external_mocap import MotionCapture
    from rotorpy.sensors.imu import Imu
    from rotorpy.simulate import simulate
    from rotorpy.vehicles.hummingbird_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor
    from rotorpy.wind.default_winds import NoWind
    from rotorpy.world import World

    x0 = np.array([0.0, 0.0, 5.0])  # RotorPy is z-up
    state = {"x": x0, "v": np.zeros(3), "q": np.array([0, 0, 0, 1.0]), "w": np.zeros(3),
             "wind": np.zeros(3), "rotor_speeds": np.ones(4) * 1788.53}
    vehicle = Multirotor(quad_params, initial_state=state)
    world = World.empty([-10, 10, -10, 10, -1, 20])
    mocap = MotionCapture(sampling_rate=int(1 / T_STEP), mocap_params={
        "pos_noise_density": np.zeros(3), "vel_noise_density": np.zeros(3),
        "att_noise_density": np.zeros(3), "rate_noise_density": np.zeros(3),
        "vel_artifact_max": 0, "vel_artifact_prob": 0, "rate_artifact_max": 0,
        "rate_artifact_prob": 0})
    t0 = time.perf_counter()
    out = simulate(world, state, vehicle, SE3Control(quad_params),
                   _StepTraj(x0, [0.5, 0.0, 0.0], np.radians(10.0)), NoWind(),
                   Imu(sampling_rate=int(1 / T_STEP)), mocap, NullEstimator(), T_FINAL, T_STEP,
                   0.25, use_mocap=False, terminate=False)
    elapsed = time.perf_counter() - t0
    return (len(out[0]) - 1) / elapsed
