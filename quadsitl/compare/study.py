"""The cases of the comparison, and flying them: both controllers on identical conditions.

Every case flies two vehicles in one Fleet, identical but for ATT_CTRL (0 the paper's PID, 1 the
geometric controller), on the quaternion body (SIM_BODY 1, valid at every attitude), with the
paper's integrator (explicit Euler, dt = 0.01 s). Both are told the same thing the way a MAVLink
client tells them: each setpoint is a SET_ATTITUDE_TARGET message, decoded and applied by the
simulator's own setpoint code (autopilot/setpoints.py), with ATT_THR_MODE 1 so that its thrust is the
ż reference of the shared vertical loop (0.5 holds the altitude rate at zero). A setpoint the
decoding refuses (pitch at the Euler guard) is reported as refused, for both.

Conditions: `ideal` is the paper's vehicle (Table 2, Table 3, ideal actuators: no rotor limit, no
lag), the setting both designs assume; `realistic` is the realistic airframe (rotor speeds within
[0, Ω_max], 30 ms lag, 10 ms delay, |M1|, |M2| ≤ 1.5 N·m, |M3| ≤ 0.3 N·m), where both saturate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from quadsitl.core import record as rec
from quadsitl.core.attitude import quat_from_euler
from quadsitl.core.fleet import Fleet
from quadsitl.core.params import Config, paper, realistic
from quadsitl.autopilot import setpoints

DT = 0.01
INTEGRATOR = "euler"
CONTROLLERS = {"pid": 0, "geometric": 1}
CONDITIONS: dict[str, Callable[[], Config]] = {
    "ideal": lambda: paper().replace_param("SIM_BODY", 1),
    "realistic": realistic,
}
CONDITION_TEXT = {
    "ideal": "the paper's vehicle: Table 2 plant, Table 3 gains, ideal actuators, no moment limits",
    "realistic": "the realistic airframe: rotor speeds within [0, Ω_max], 30 ms motor lag, 10 ms "
                 "delay, |M1|, |M2| ≤ 1.5 N·m, |M3| ≤ 0.3 N·m, anti-windup, body drag, a 4S battery, "
                 "and simulated sensors with the EKF in the loop (both controllers fly on its "
                 "estimate; no wind)",
}
START_ALTITUDE_M = 1000.0  # high enough that no case reaches the ground (metrics.py checks)
HOLD = 0.5  # SET_ATTITUDE_TARGET thrust with ATT_THR_MODE 1: ż reference 0

COLS = rec.columns("Z", "VZ", "PHI", "THETA", "PSI", "P", "Q", "R", "Q_W", "Q_X", "Q_Y", "Q_Z",
                       "C_PHI", "C_THETA", "C_PSI", "W_1", "W_2", "W_3", "W_4", "S_STATUS",
                       "S_LANDED")
COLUMN = {name: j for j, name in enumerate(("z", "vz", "phi", "theta", "psi", "p", "q", "r", "qw",
                                            "qx", "qy", "qz", "c_phi", "c_theta", "c_psi", "w1",
                                            "w2", "w3", "w4", "status", "landed"))}


@dataclass(frozen=True)
class Setpoint:
    """One SET_ATTITUDE_TARGET: attitude (rad; None: ignored), body rates (rad/s), thrust."""

    attitude: tuple[float, float, float] | None
    rates: tuple[float, float, float] = (0.0, 0.0, 0.0)
    thrust: float = HOLD

    def message(self):
        mask = setpoints.ATTITUDE_IGNORE if self.attitude is None else 0
        q = quat_from_euler(*self.attitude) if self.attitude is not None else (1.0, 0.0, 0.0, 0.0)
        return mavlink.MAVLink_set_attitude_target_message(0, 1, 1, mask, q, *self.rates,
                                                           self.thrust)


@dataclass(frozen=True)
class Case:
    """One flight: its kind, horizon, start, and the setpoint sent at step k (None: nothing new).
    channels: the commanded channels whose step response is measured (deg, or m/s for ż)."""

    name: str
    kind: str  # "step", "flip" or "track"
    title: str
    duration_s: float
    program: Callable[[int, float], Setpoint | None]
    channels: tuple[tuple[str, float], ...] = ()
    start_altitude_m: float = START_ALTITUDE_M
    track_from_s: float = 0.0  # track: errors measured from this time on

    @property
    def n_steps(self) -> int:
        return round(self.duration_s / DT)


def _once(sp: Setpoint) -> Callable[[int, float], Setpoint | None]:
    return lambda k, t: sp if k == 0 else None


def step(axis: str, deg: float) -> Case:
    att = [0.0, 0.0, 0.0]
    att[("roll", "pitch", "yaw").index(axis)] = math.radians(deg)
    return Case(f"{axis}_{deg:g}", "step", f"{axis} step {deg:g}°", 6.0,
                _once(Setpoint(tuple(att))), ((axis, deg),))


def paper_steps() -> Case:
    """The paper's section 4: roll −10°, pitch +10°, yaw +10°, ż = +1 m/s (thrust 0.25 with
    ZVEL_MAX_DN = 2 m/s) from hover at 5 m, 2 s."""
    sp = Setpoint(tuple(math.radians(a) for a in (-10.0, 10.0, 10.0)), thrust=0.25)
    return Case("paper", "step", "the paper's steps (section 4)", 2.0, _once(sp),
                (("roll", -10.0), ("pitch", 10.0), ("yaw", 10.0), ("zdot", 1.0)),
                start_altitude_m=5.0)


FLIP_RATE = math.pi  # rad/s: 180°/s for 2 s is one full roll
FLIP_S = 2.0


def flip() -> Case:
    """A roll flip: body roll rate 180°/s alone (attitude ignored) for 2 s, then level."""
    def program(k: int, t: float) -> Setpoint | None:
        if k == 0:
            return Setpoint(None, (FLIP_RATE, 0.0, 0.0))
        if k == round(FLIP_S / DT):
            return Setpoint((0.0, 0.0, 0.0))
        return None

    return Case("flip", "flip", "roll flip: 180°/s for 2 s, then level", 6.0, program)


SINE = ((math.radians(30.0), 0.5), (math.radians(20.0), 0.25))  # (amplitude, Hz) of roll, pitch


def sine_reference(t: float) -> Setpoint:
    """φ_d = 30° sin(2π·0.5 t), θ_d = 20° sin(2π·0.25 t), ψ_d = 0, with the body rates of that
    motion (p = φ̇ − sin θ·ψ̇, q = cos φ·θ̇ + sin φ cos θ·ψ̇, r = −sin φ·θ̇ + cos φ cos θ·ψ̇)."""
    (a1, f1), (a2, f2) = SINE
    phi, dphi = a1 * math.sin(2 * math.pi * f1 * t), a1 * 2 * math.pi * f1 * math.cos(2 * math.pi * f1 * t)
    theta, dtheta = a2 * math.sin(2 * math.pi * f2 * t), a2 * 2 * math.pi * f2 * math.cos(2 * math.pi * f2 * t)
    return Setpoint((phi, theta, 0.0), (dphi, math.cos(phi) * dtheta, -math.sin(phi) * dtheta))


def sine() -> Case:
    return Case("sine", "track", "tracking roll 30° at 0.5 Hz with pitch 20° at 0.25 Hz", 8.0,
                lambda k, t: sine_reference(t), track_from_s=2.0)


STEP_DEGREES = (10.0, 30.0, 60.0, 90.0)


def cases() -> list[Case]:
    """Every case, in the report's order."""
    return ([paper_steps()] + [step("roll", d) for d in STEP_DEGREES]
            + [step("pitch", d) for d in STEP_DEGREES] + [step("yaw", d) for d in STEP_DEGREES]
            + [flip(), sine()])


@dataclass
class Flight:
    """One case flown by both controllers: the recorded columns COLS, (n + 1, 2, len(COLS)), or
    the decoding's refusal of one of its setpoints."""

    case: Case
    condition: str
    config: Config
    t: np.ndarray | None = None
    out: np.ndarray | None = None
    refused: str | None = None


def configs_of(condition: str) -> list[Config]:
    """The condition's vehicle with each controller, in CONTROLLERS' order."""
    base = CONDITIONS[condition]().replace_param("ATT_THR_MODE", 1)
    return [base.replace_param("ATT_CTRL", v) for v in CONTROLLERS.values()]


def fly(case: Case, condition: str) -> Flight:
    """Fly the case with both controllers from hover at its altitude."""
    configs = configs_of(condition)
    flight = Flight(case, condition, configs[0])
    fleet = Fleet(configs, dt=DT, integrator=INTEGRATOR)
    for i in range(len(configs)):
        fleet.reset(i, [0, 0, -case.start_altitude_m] + [0] * 9, armed=True)
    guard = math.radians(configs[0].plant.tilt_guard_deg)
    out = np.empty((case.n_steps + 1, len(configs), len(COLS)))
    out[0] = fleet.record(0, COLS)[0]
    for k in range(case.n_steps):
        sp = case.program(k, k * DT)
        if sp is not None:
            try:
                decoded = setpoints.decode_attitude_target(sp.message(), guard)
            except setpoints.SetpointRejected as exc:
                flight.refused = str(exc)
                return flight
            for i, config in enumerate(configs):
                setpoints.apply_attitude(fleet.ws[i], decoded, config)
        out[k + 1] = fleet.record(1, COLS)[1]
    flight.t = np.arange(case.n_steps + 1) * DT
    flight.out = out
    return flight
