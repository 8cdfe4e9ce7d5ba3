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
[0, Ω_max], 30 ms lag, 10 ms delay, |M1|, |M2| ≤ 1.5 N·m, |M3| ≤ 0.3 N·m, drag, a battery, sensors
and the EKF), where both saturate; `gust` is `ideal` with the realistic airframe's body drag in a
1-cosine gust with turbulence; `sensors` is `ideal` flown on the EKF's estimate of the simulated
sensors' readings. Each controller flies in a Fleet of its own as vehicle 0, so that both meet the
same air and the same sensor noise, drawn from the run's seed (`quadsitl compare --seed`).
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
GUST = {"SIM_GUST_SPD": 8.0, "SIM_GUST_DIR": 0.0, "SIM_GUST_T": 2.0, "SIM_WIND_TURB": 1.0}
"""The gust: 8 m/s peak from the north over 2 s from the start of each case (½·A·(1 − cos 2πt/T)),
with ArduPilot SITL's turbulence of 1 m/s standard deviation; at its peak the drag is ≈ 2.7 N,
22 % of the weight (the outer loop's 20° tilt limit holds 36 %)."""


def _ideal(seed: int) -> Config:
    return paper().replace_param("SIM_BODY", 1)


def _gust(seed: int) -> Config:
    c = _ideal(seed)
    for name in ("SIM_DRAG_LIN_XY", "SIM_DRAG_LIN_Z", "SIM_DRAG_QUAD_XY", "SIM_DRAG_QUAD_Z"):
        c = c.replace_param(name, realistic().get_param(name))
    for name, value in GUST.items():
        c = c.replace_param(name, value)
    return c.replace_param("SIM_WIND_SEED", seed)


def _sensors(seed: int) -> Config:
    return _ideal(seed).replace_param("SIM_SENSORS", 1).replace_param("SIM_SEED", seed)


def _realistic(seed: int) -> Config:
    return realistic().replace_param("SIM_SEED", seed)


CONDITIONS: dict[str, Callable[[int], Config]] = {
    "ideal": _ideal, "realistic": _realistic, "gust": _gust, "sensors": _sensors,
}
CONDITION_TEXT = {
    "ideal": "the paper's vehicle: Table 2 plant, Table 3 gains, ideal actuators, no moment limits",
    "realistic": "the realistic airframe: rotor speeds within [0, Ω_max], 30 ms motor lag, 10 ms "
                 "delay, |M1|, |M2| ≤ 1.5 N·m, |M3| ≤ 0.3 N·m, anti-windup, body drag, a 4S battery, "
                 "and simulated sensors with the EKF in the loop (both controllers fly on its "
                 "estimate; no wind)",
    "gust": "`ideal` with the realistic airframe's body drag, in a 1-cosine gust of 8 m/s from the "
            "north over the first 2 s of each case, with turbulence of 1 m/s standard deviation "
            "(ArduPilot SITL's SIM_WIND_TURB); the truth as the estimate",
    "sensors": "`ideal` with simulated sensors (IMU, barometer, GNSS, magnetometer at their "
               "datasheet defaults, docs/estimation.md) and both controllers flying on the EKF's "
               "estimate; no wind",
}
CONDITION_CASES = {"gust": ("paper", "hold", "roll_30", "sine")}
"""The cases a condition flies, where not all: a force through the centre of mass (the drag) moves
no attitude, so the gust's attitude steps would repeat `ideal`'s but for the altitude."""
START_ALTITUDE_M = 1000.0  # high enough that no case reaches the ground (metrics.py checks)
HOLD = 0.5  # SET_ATTITUDE_TARGET thrust with ATT_THR_MODE 1: ż reference 0

_NAMES = (("X", "x"), ("Y", "y"), ("Z", "z"), ("VZ", "vz"), ("PHI", "phi"), ("THETA", "theta"),
          ("PSI", "psi"), ("P", "p"), ("Q", "q"), ("R", "r"), ("Q_W", "qw"), ("Q_X", "qx"),
          ("Q_Y", "qy"), ("Q_Z", "qz"), ("C_PHI", "c_phi"), ("C_THETA", "c_theta"),
          ("C_PSI", "c_psi"), ("W_1", "w1"), ("W_2", "w2"), ("W_3", "w3"), ("W_4", "w4"),
          ("S_STATUS", "status"), ("S_LANDED", "landed"))
COLS = rec.columns(*(col for col, _ in _NAMES))
COLUMN = {name: j for j, (_, name) in enumerate(_NAMES)}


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


HOLD_MASK = 0b110111111000  # SET_POSITION_TARGET_LOCAL_NED: position only (no yaw)


@dataclass(frozen=True)
class PositionHold:
    """One SET_POSITION_TARGET_LOCAL_NED: hold this NED position (m), through the outer loop."""

    position: tuple[float, float, float]

    def message(self):
        return mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, HOLD_MASK, *self.position, 0, 0, 0, 0, 0, 0, 0, 0)


@dataclass(frozen=True)
class Case:
    """One flight: its kind, horizon, start, and the setpoint sent at step k (None: nothing new).
    channels: the commanded channels whose step response is measured (deg, or m/s for ż)."""

    name: str
    kind: str  # "step", "flip", "track" or "hold"
    title: str
    duration_s: float
    program: Callable[[int, float], Setpoint | PositionHold | None]
    channels: tuple[tuple[str, float], ...] = ()
    start_altitude_m: float = START_ALTITUDE_M
    track_from_s: float = 0.0  # track: errors measured from this time on

    @property
    def n_steps(self) -> int:
        return round(self.duration_s / DT)


def _once(sp: Setpoint | PositionHold) -> Callable[[int, float], Setpoint | PositionHold | None]:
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


def hold() -> Case:
    """Position hold where the case starts (the outer loop onto each attitude controller)."""
    return Case("hold", "hold", "position hold", 6.0,
                _once(PositionHold((0.0, 0.0, -START_ALTITUDE_M))))


STEP_DEGREES = (10.0, 30.0, 60.0, 90.0)


def cases(condition: str | None = None) -> list[Case]:
    """Every case the condition flies (None: every case), in the report's order."""
    every = ([paper_steps()] + [step("roll", d) for d in STEP_DEGREES]
             + [step("pitch", d) for d in STEP_DEGREES] + [step("yaw", d) for d in STEP_DEGREES]
             + [flip(), sine(), hold()])
    names = CONDITION_CASES.get(condition)
    return [c for c in every if names is None or c.name in names]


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


def configs_of(condition: str, seed: int = 0) -> list[Config]:
    """The condition's vehicle with each controller, in CONTROLLERS' order."""
    base = CONDITIONS[condition](seed).replace_param("ATT_THR_MODE", 1)
    return [base.replace_param("ATT_CTRL", v) for v in CONTROLLERS.values()]


def _apply(fleet: Fleet, sp: Setpoint | PositionHold, guard: float, config: Config) -> None:
    """Decode sp's message as the simulator does and write it into the fleet's vehicle
    (SetpointRejected if the decoding refuses it)."""
    w = fleet.ws[0]
    if isinstance(sp, PositionHold):
        setpoints.apply_position(w, setpoints.decode_position_target(sp.message(), w))
    else:
        setpoints.apply_attitude(w, setpoints.decode_attitude_target(sp.message(), guard), config)


def fly(case: Case, condition: str, seed: int = 0) -> Flight:
    """Fly the case with both controllers from hover at its altitude, each in its own Fleet."""
    configs = configs_of(condition, seed)
    flight = Flight(case, condition, configs[0])
    fleets = [Fleet(c, dt=DT, integrator=INTEGRATOR) for c in configs]
    for fleet in fleets:
        fleet.reset(0, [0, 0, -case.start_altitude_m] + [0] * 9, armed=True)
    guard = math.radians(configs[0].plant.tilt_guard_deg)
    out = np.empty((case.n_steps + 1, len(configs), len(COLS)))
    for i, fleet in enumerate(fleets):
        out[0, i] = fleet.record(0, COLS)[0, 0]
    for k in range(case.n_steps):
        sp = case.program(k, k * DT)
        for i, fleet in enumerate(fleets):
            if sp is not None:
                try:
                    _apply(fleet, sp, guard, configs[i])
                except setpoints.SetpointRejected as exc:
                    flight.refused = str(exc)
                    return flight
            out[k + 1, i] = fleet.record(1, COLS)[1, 0]
    flight.t = np.arange(case.n_steps + 1) * DT
    flight.out = out
    return flight
