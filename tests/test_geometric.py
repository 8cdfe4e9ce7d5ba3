"""The geometric attitude controller (ATT_CTRL 1, control/geometric.py): the Lyapunov property of
Lee, Leok and McClamroch (CDC 2010, Proposition 1, attitude-controlled flight), checked on the
simulated vehicle, and the parameter that selects it, through the protocol.

The closed loop is J ė_Ω = −k_R e_R − k_Ω e_Ω. With Ψ = ½ tr(I − R_dᵀR), Ψ̇ = e_R·e_Ω and
ė_R = C e_Ω with C = ½(tr(RᵀR_d) I − RᵀR_d), ‖C‖ ≤ 1, the function

    V = ½ e_Ω·J e_Ω + k_R Ψ + c e_R·e_Ω

has V̇ ≤ −zᵀ W z, z = (‖e_R‖, ‖e_Ω‖), W = [[c k_R/λ_max, −c k_Ω/(2 λ_min)], [·, k_Ω − c]]: W is
positive definite, and V positive definite, for

    0 < c < min(k_Ω, √(k_R λ_min), 4 k_R k_Ω λ_min² / (k_Ω² λ_max + 4 k_R λ_min²))

(λ of J). The theorem's region, Ψ(0) < 2 and ‖e_Ω(0)‖² < 2 k_R (2 − Ψ(0)) / λ_min, is where V
bounds the error (e_R also vanishes at Ψ = 2, a half turn away) and the error decays exponentially.
With unsaturated actuators (the paper's ideal ones), RK4 and dt = 1 ms, V must not increase at any
step beyond rounding."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec
from quadsitl.core.attitude import quat_from_euler
from quadsitl.core.fleet import Fleet
from quadsitl.core.params import paper
from quadsitl.autopilot.params_protocol import bytewise_float_to_int, int_to_bytewise_float
from test_sitl_core import att_target, make, set_param, start_offboard, stream

CONFIG = paper().replace_param("SIM_BODY", 1).replace_param("ATT_CTRL", 1)
KR, KW = CONFIG.gains.geo_kr, CONFIG.gains.geo_kw
J = np.array([CONFIG.plant.ixx_kgm2, CONFIG.plant.iyy_kgm2, CONFIG.plant.izz_kgm2])
LMIN, LMAX = J.min(), J.max()
C_BOUND = min(KW, math.sqrt(KR * LMIN), 4 * KR * KW * LMIN**2 / (KW**2 * LMAX + 4 * KR * LMIN**2))
C = 0.9 * C_BOUND
DT = 0.001
COLS = rec.columns("Q_W", "Q_X", "Q_Y", "Q_Z", "P", "Q", "R", "C_PHI", "C_THETA", "C_PSI",
                       "C_P", "C_Q", "C_R")


def rotation(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def vee(s):
    return np.array([s[2, 1], s[0, 2], s[1, 0]])


def lyapunov(row, c=C, kr=KR):
    """V, Ψ, e_Ω of one recorded row (the paper's definitions, written apart from the kernel's)."""
    r = rotation(row[0:4])
    rd = rotation(np.array(quat_from_euler(*row[7:10])))
    e_r = 0.5 * vee(rd.T @ r - r.T @ rd)
    e_w = row[4:7] - r.T @ rd @ row[10:13]
    psi = 0.5 * np.trace(np.eye(3) - rd.T @ r)
    return 0.5 * e_w @ (J * e_w) + kr * psi + c * e_r @ e_w, psi, e_w


def fly(start_att, start_rates, target_att, target_rates=(0.0, 0.0, 0.0), seconds=4.0, kw=KW):
    """The vehicle 1 km up at start_att with body rates start_rates, told target_att (and, with
    target_rates and no attitude, to turn at them): the recorded columns COLS. Thrust does not
    enter the attitude dynamics: it is held at zero (collective), so that no attitude, upside down
    included, drives the vehicle to the ground within the flight."""
    fleet = Fleet(CONFIG, dt=DT, integrator="rk4")
    fleet.reset(0, [0, 0, -1000, 0, 0, 0, *start_att, *start_rates], armed=True)
    w = fleet.ws[0]
    w[rec.C_PHI], w[rec.C_THETA], w[rec.C_PSI] = target_att
    w[rec.C_P], w[rec.C_Q], w[rec.C_R] = target_rates
    w[rec.C_THRUST] = 0.0
    w[rec.C_MODE] = rec.MODE_COLLECTIVE | (rec.MODE_RATES if any(target_rates) else 0)
    w[rec.G_GEO_KW] = kw  # the column itself: ATT_GEO_KW refuses a sign the checker must catch
    out = fleet.record(round(seconds / DT), COLS)[:, 0]
    assert fleet.status(0) == rec.STATUS_OK
    return out


def increases(out, c=C):
    """The largest step-to-step increase of V, relative to V at the start; and V and Ψ."""
    v, psi = np.array([lyapunov(row, c)[:2] for row in out]).T
    return np.diff(v).max() / v[0], v, psi


def region(att, rates, target):
    """Ψ(0) and whether (att, rates) is inside the theorem's region about target."""
    row = np.concatenate([quat_from_euler(*att), rates, target, np.zeros(3)])
    _, psi, e_w = lyapunov(row)
    return psi, psi < 2 and e_w @ e_w < 2 * KR * (2 - psi) / LMIN


def random_cases(n, seed=20):
    rng = np.random.default_rng(seed)
    cases = []
    while len(cases) < n:
        att = rng.uniform([-math.pi, -1.5, -math.pi], [math.pi, 1.5, math.pi])
        target = rng.uniform([-math.pi, -1.5, -math.pi], [math.pi, 1.5, math.pi])
        rates = rng.normal(0.0, 1.0, 3)
        psi, inside = region(att, rates, target)
        if inside and psi < 1.9:  # up to ≈ 155° of attitude error
            cases.append((att, rates, target))
    return cases


def test_the_cross_term_bound_is_the_one_the_theorem_needs():
    # With Table 2's inertia and the declared gains: c below 0.0435 (the third bound binds).
    assert C_BOUND == pytest.approx(0.04353, abs=1e-4)


@pytest.mark.parametrize("case", random_cases(6), ids=lambda c: "")
def test_v_does_not_increase_from_errors_inside_the_region(case):
    att, rates, target = case
    rise, v, psi = increases(fly(att, rates, target))
    assert rise <= 1e-12, rise
    assert psi.max() < 2.0  # the error never reaches the half turn where e_R vanishes
    assert v[-1] < 1e-3 * v[0]  # and the function is not flat: the error decays


def test_v_does_not_increase_while_tracking_a_turning_reference():
    # Ω_d constant (MODE_RATES): R_d turns at 40, −25, 60 °/s while the vehicle starts 60° off.
    out = fly((1.0, 0.3, -0.5), (0.5, -0.5, 0.2), (0.0, 0.0, 0.0),
              target_rates=np.radians((40.0, -25.0, 60.0)))
    rise, v, _ = increases(out)
    assert rise <= 1e-12, rise
    assert v[-1] < 1e-3 * v[0]


def test_the_checker_catches_a_flipped_damping_gain():
    att, rates, target = random_cases(1)[0]
    rise, _, _ = increases(fly(att, rates, target, seconds=1.0, kw=-KW))
    assert rise > 1e-3


def test_the_checker_catches_a_cross_term_above_its_bound():
    # At R = R_d, V̇ = (c − k_Ω)‖e_Ω‖²: with c = 2 k_Ω it rises from the first step.
    out = fly((0.2, 0.1, 0.3), (1.0, -1.0, 0.5), (0.2, 0.1, 0.3), seconds=0.5)
    assert increases(out, c=2 * KW)[0] > 1e-3
    assert increases(out)[0] <= 1e-12  # the same flight, with the theorem's c


def test_outside_the_region_the_error_need_not_decay():
    # A half turn away at rest (Ψ = 2): e_R = 0, no moment, the error stays.
    _, inside = region((math.pi, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert not inside
    _, v, psi = increases(fly((math.pi, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), seconds=1.0))
    assert psi[-1] == pytest.approx(2.0, abs=1e-9)


def _roll_after(controller, seconds=0.5):
    """Roll (deg) after `seconds` of a 60° roll setpoint in OFFBOARD, with ATT_CTRL set by
    PARAM_SET."""
    sim, net, c = make(start_altitude_m=50)
    (echo,) = set_param(c, "ATT_CTRL", int_to_bytewise_float(controller), M.MAV_PARAM_TYPE_INT32)
    assert echo.param_id == "ATT_CTRL" and bytewise_float_to_int(echo.param_value) == controller
    sp = att_target(q=quat_from_euler(math.radians(60), 0.0, 0.0), thrust=0.5)
    start_offboard(c, sp)
    stream(c, sp, seconds, 0.05)
    return math.degrees(sim.fleet.ws[0, rec.PHI])


def test_att_ctrl_set_over_mavlink_selects_the_geometric_controller():
    # The geometric law's restoring moment is k_R·sin(error) where the PID's is KP·error: from a
    # 60° step the geometric vehicle rolls slower at first (both are the same at small angles).
    pid, geo = _roll_after(0), _roll_after(1)
    assert geo < pid - 1.0, (pid, geo)


def test_the_geometric_controller_flies_position_targets_of_the_outer_loop():
    # SET_POSITION_TARGET_LOCAL_NED through the outer loop onto the geometric law, on the default
    # (Euler) body: the attitude it acts on is then the quaternion of the Euler angles.
    sim, net, c = make(start_altitude_m=3)
    set_param(c, "ATT_CTRL", int_to_bytewise_float(1), M.MAV_PARAM_TYPE_INT32)
    w = sim.vehicles[0].row
    assert w[rec.G_CTRL] == 1 and w[rec.K_BODY] == 0
    sp = M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0b110111111000, 6, -4, -3,
                                                         0, 0, 0, 0, 0, 0, 0, 0)
    start_offboard(c, sp)
    stream(c, sp, 20.0, 1.0)
    assert math.hypot(w[rec.X] - 6, w[rec.Y] + 4) < 0.2 and abs(w[rec.Z] + 3) < 0.2


def test_on_either_body_the_geometric_controller_flies_the_same_step():
    # Euler angles or a quaternion: the same body, explicit Euler at 1 ms, so the two agree to O(dt).
    attitudes = []
    for body in (0, 1):
        config = paper().replace_param("SIM_BODY", body).replace_param("ATT_CTRL", 1)
        fleet = Fleet(config, dt=DT)
        fleet.reset(0, [0, 0, -100] + [0] * 9, armed=True)
        fleet.ws[0, rec.C_PHI], fleet.ws[0, rec.C_THETA], fleet.ws[0, rec.C_PSI] = 0.5, 0.3, 0.8
        attitudes.append(fleet.record(5000, rec.LAYOUT.cols("PHI", "THETA", "PSI"))[:, 0])
    assert np.abs(attitudes[0] - attitudes[1]).max() < 1e-3
    assert np.abs(attitudes[1][-1] - (0.5, 0.3, 0.8)).max() < 0.02
