"""The quaternion body (SIM_BODY 1): the paper's rigid-body dynamics at every attitude.

The same section-2.4 forces and moments as the Euler-angle body, so at identical states the two
give the same derivatives, and with RK4 both converge to the same trajectory; unlike the Euler
body it flies through ±90° of pitch, keeps |q| = 1, and conserves what a torque-free body does."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadsitl.core import record as rec
from quadsitl.core.attitude import quat_from_euler
from quadsitl.core.fleet import Fleet, write_params
from quadsitl.core.params import Config, Gains, paper, realistic
from quadsitl.model import rigid_body, rigid_body_quat

TWO_PI = 2.0 * math.pi
Q_COLS = [rec.column(n) for n in ("Q_W", "Q_X", "Q_Y", "Q_Z")]
OPEN_LOOP = Config(gains=Gains(*([0.0] * 12)))  # T = m·g, M = 0 while armed; both 0 disarmed


def body_of(config: Config):
    w = np.zeros(rec.WIDTH)
    write_params(w, config, 0.01)
    return rigid_body.constants(w)


def euler_rates(q, dq):
    """d/dt of core/attitude.py's euler_from_quat along q̇ = dq (q a unit quaternion)."""
    w, x, y, z = q
    dw, dx, dy, dz = dq

    def datan2(a, b, da, db):
        return (b * da - a * db) / (a * a + b * b)

    dphi = datan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y),
                  2 * (dw * x + w * dx + dy * z + y * dz), -4 * (x * dx + y * dy))
    s = 2 * (w * y - z * x)
    dtheta = 2 * (dw * y + w * dy - dz * x - z * dx) / math.sqrt(1 - s * s)
    dpsi = datan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z),
                  2 * (dw * z + w * dz + dx * y + x * dy), -4 * (y * dy + z * dz))
    return dphi, dtheta, dpsi


def both_derivatives(body, s, u, conjugate=False):
    """(Euler body's twelve derivatives, the quaternion body's mapped to the same twelve)."""
    q = quat_from_euler(*s[6:9])
    if conjugate:  # the other convention (NED → body): must not agree
        q = (q[0], -q[1], -q[2], -q[3])
    de = rigid_body.derivatives(body, *s, *u)
    dq = rigid_body_quat.derivatives(body, *s[3:6], *q, *s[9:12], *u)
    return np.array(de), np.array(dq[:6] + euler_rates(q, dq[6:10]) + dq[10:])


def test_at_identical_states_the_two_bodies_have_the_same_derivatives():
    rng = np.random.default_rng(20)
    worst = 0.0
    for _ in range(500):
        config = paper()
        for name in ("SIM_IXX", "SIM_IYY", "SIM_IZZ"):  # all three inertia quotients at work
            config = config.replace_param(name, float(rng.uniform(0.01, 0.06)))
        body = body_of(config)
        s = (*rng.normal(0, 10, 3), *rng.normal(0, 3, 3), rng.uniform(-math.pi, math.pi),
             rng.uniform(-1.4, 1.4), rng.uniform(-math.pi, math.pi), *rng.normal(0, 3, 3))
        u = (rng.uniform(0, 24), *rng.normal(0, 0.5, 3))  # |θ| < 80°, away from the singularity
        de, dq = both_derivatives(body, s, u)
        worst = max(worst, np.abs(de - dq).max())
        # and the comparison can fail: the conjugate quaternion tilts the thrust the other way
        de, dc = both_derivatives(body, s, u, conjugate=True)
        assert np.abs(de - dc).max() > 1e-3
    assert worst <= 1e-12, worst


def _rk4_final(step, dt, horizon=1.0):
    """Open loop (thrust and moments held) from a tumbling state, stepped by one body's RK4."""
    body = body_of(paper())
    x = (0.0, 0.0, -100.0, 1.0, -0.5, 0.2, 0.3, -0.2, 0.5, 0.8, -0.6, 1.1)
    u = (14.0, 0.04, -0.03, 0.01)
    qa = quat_from_euler(*x[6:9])
    pitch = 0.0
    for _ in range(round(horizon / dt)):
        if step is rigid_body.rk4_step:
            x = step(body, dt, x, u)
        else:
            x, qa = step(body, dt, x, qa, u)
        pitch = max(pitch, abs(x[7]))
    return np.array(x), pitch


def _distance(a, b):
    d = a - b
    d[6:9] = (d[6:9] + math.pi) % TWO_PI - math.pi  # angles: the same attitude
    return np.abs(d).max()


def test_with_rk4_both_bodies_converge_to_the_same_trajectory_at_fourth_order():
    dts = [0.04 / 2**k for k in range(4)]
    gaps, errors_euler, errors_quat = [], [], []
    reference, _ = _rk4_final(rigid_body_quat.rk4_step, dts[-1] / 8)
    for dt in dts:
        e, pitch = _rk4_final(rigid_body.rk4_step, dt)
        q, _ = _rk4_final(rigid_body_quat.rk4_step, dt)
        assert math.radians(60) < pitch < math.radians(85)  # tumbling, clear of the singularity
        gaps.append(_distance(e, q))
        errors_euler.append(_distance(e, reference))
        errors_quat.append(_distance(q, reference))
    for errors in (gaps, errors_euler, errors_quat):
        orders = [math.log2(a / b) for a, b in zip(errors, errors[1:])]
        # measured: gap 3.90, 3.95, 3.98; each body 3.89–3.97 (Euler), 3.99–4.00 (quaternion)
        assert all(3.7 < o < 4.3 for o in orders), orders
    assert gaps[-1] < 1e-8


@pytest.mark.parametrize("axis", [0, 1])
def test_a_constant_moment_rolls_or_pitches_it_through_360_degrees(axis):
    """From rest, a constant moment about one principal axis: ω = α·t and the rotation angle
    ½·α·t² exactly, so q = (cos ½a, sin ½a along the axis) — through 90° of pitch as well."""
    body = body_of(paper())
    alpha = 4.0
    u = (0.0, 0.0232 * alpha, 0.0, 0.0) if axis == 0 else (0.0, 0.0, 0.0232 * alpha, 0.0)
    dt = 0.01
    n = round(math.sqrt(2 * TWO_PI * 1.1 / alpha) / dt)  # past 360°
    x = (0.0, 0.0, -100.0) + (0.0,) * 9
    qa = (1.0, 0.0, 0.0, 0.0)
    worst = 0.0
    for k in range(1, n + 1):
        x, qa = rigid_body_quat.rk4_step(body, dt, x, qa, u)
        half = 0.25 * alpha * (k * dt) ** 2
        exact = (math.cos(half), math.sin(half), 0.0, 0.0) if axis == 0 else \
            (math.cos(half), 0.0, math.sin(half), 0.0)
        worst = max(worst, np.abs(np.array(qa) - exact).max())
        assert abs(np.linalg.norm(qa) - 1.0) <= 1e-15
    assert 2 * half > TWO_PI
    assert worst < 1e-7, worst  # measured 1.7e-8: RK4 at ω·dt ≈ 0.07
    assert x[9 + axis] == pytest.approx(alpha * n * dt, rel=1e-12)


def _flip(body: int, integrator: str, rates, armed: bool, seconds=1.0, dt=0.01, config=OPEN_LOOP):
    fleet = Fleet(config.replace_param("SIM_BODY", body), dt=dt, integrator=integrator)
    fleet.reset(0, [0, 0, -1000, 0, 0, 0, 0, 0, 0, *rates], armed=armed)
    rows = fleet.record(round(seconds / dt), list(range(12)) + Q_COLS)[:, 0]
    return fleet, rows


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_the_quaternion_body_flies_a_pitch_flip_where_the_euler_body_stops(integrator):
    """Disarmed (no thrust, no moment), pitching at 2π rad/s about a principal axis for 1 s."""
    euler, _ = _flip(0, integrator, (0.0, TWO_PI, 0.0), armed=False)
    assert euler.status(0) == rec.STATUS_SINGULAR
    assert abs(euler.state[0, rec.THETA]) >= math.radians(89)

    fleet, rows = _flip(1, integrator, (0.0, TWO_PI, 0.0), armed=False)
    assert fleet.status(0) == rec.STATUS_OK
    assert np.all(rows[:, 9:12] == (0.0, TWO_PI, 0.0))  # torque-free about a principal axis
    q = rows[:, 12:16]
    assert np.abs(np.linalg.norm(q, axis=1) - 1.0).max() <= 1e-15
    assert np.abs(q[:, [1, 3]]).max() == 0.0  # it turns about body y only
    k = np.arange(len(rows))
    if integrator == "rk4":
        angle = TWO_PI * k * 0.01
    else:  # explicit Euler then renormalising turns 2·atan(½·ω·dt) a step, exactly
        angle = k * 2 * math.atan(0.5 * TWO_PI * 0.01)
    tol = 1e-7 if integrator == "rk4" else 1e-12  # RK4: measured 1.5e-8
    assert np.abs(q[:, 0] - np.cos(angle / 2)).max() < tol
    assert np.abs(q[:, 2] - np.sin(angle / 2)).max() < tol
    # The derived Euler angles went over the top: 90° of pitch, then upside down (φ = ψ = 180°).
    assert rows[:, rec.THETA].max() > math.radians(89.9)
    upside_down = np.abs(rows[:, rec.PHI]) > math.radians(179)
    assert upside_down.any() and np.all(np.abs(rows[upside_down, rec.THETA]) < math.radians(90))


def test_a_roll_flip_flies_through_360_degrees_on_both_bodies_alike():
    """A pure roll never meets the Euler singularity (it is in pitch only): both bodies roll
    through 360° with the thrust turning with them, and agree to RK4's accuracy."""
    euler, re = _flip(0, "rk4", (TWO_PI, 0.0, 0.0), armed=True)
    quat, rq = _flip(1, "rk4", (TWO_PI, 0.0, 0.0), armed=True)
    assert euler.status(0) == quat.status(0) == rec.STATUS_OK
    assert re[-1, rec.PHI] == pytest.approx(TWO_PI)  # the Euler body's φ is integrated, unwrapped
    assert abs(rq[-1, rec.PHI]) < 1e-6  # the quaternion's is its principal value
    assert np.abs(np.linalg.norm(rq[:, 12:16], axis=1) - 1.0).max() <= 1e-15
    gap = max(_distance(a, b) for a, b in zip(re[:, :12], rq[:, :12]))
    assert gap < 1e-6, gap
    assert np.abs(re[:, rec.Y]).max() > 1.0  # the thrust went round with the roll


def test_a_torque_free_tumble_keeps_energy_and_angular_momentum():
    """Disarmed, with three unequal moments of inertia and rates about no principal axis: the body
    tumbles over the top (the Euler body stops at the guard); rotational energy and the angular
    momentum in NED stay what they were."""
    inertia = np.array([0.02, 0.03, 0.045])
    config = OPEN_LOOP
    for name, value in zip(("SIM_IXX", "SIM_IYY", "SIM_IZZ"), inertia):
        config = config.replace_param(name, float(value))
    rates = (0.02, 3.0, 0.02)
    euler, _ = _flip(0, "rk4", rates, armed=False, seconds=5.0, config=config)
    assert euler.status(0) == rec.STATUS_SINGULAR
    fleet, rows = _flip(1, "rk4", rates, armed=False, seconds=5.0, config=config)
    assert fleet.status(0) == rec.STATUS_OK
    assert rows[:, rec.THETA].max() > math.radians(89) and rows[:, rec.THETA].min() < math.radians(-88)
    w, x, y, z = rows[:, 12:16].T
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    momentum = np.einsum("ijk,kj->ki", R, rows[:, 9:12] * inertia)  # R(q)·I·ω, NED
    energy = 0.5 * (rows[:, 9:12] ** 2 * inertia).sum(axis=1)
    # RK4 at dt = 0.01 over 5 s: measured relative drifts 1.1e-9 (momentum), 1.2e-10 (energy)
    assert np.abs(momentum - momentum[0]).max() < 1e-8 * np.linalg.norm(momentum[0])
    assert np.abs(energy - energy[0]).max() < 1e-8 * energy[0]
    assert np.abs(np.linalg.norm(rows[:, 12:16], axis=1) - 1.0).max() <= 1e-15


def test_reset_and_a_switch_of_body_set_the_quaternion_from_the_euler_angles():
    fleet = Fleet(OPEN_LOOP.replace_param("SIM_BODY", 1))
    attitude = (0.3, -0.4, 2.5)
    fleet.reset(0, [0, 0, -50, 0, 0, 0, *attitude, 0, 0, 0], armed=False)
    assert np.array_equal(fleet.aux[0, rec.ATTITUDE_Q], quat_from_euler(*attitude))
    fleet.step(1)  # no rates: the attitude stays what was written
    assert np.allclose(fleet.state[0, 6:9], attitude, atol=1e-14, rtol=0)

    # An Euler-body vehicle tilts for a while, then switches to the quaternion body in flight:
    # the quaternion body goes on from the attitude it has, not from the one it had at reset.
    fleet = Fleet(paper())
    fleet.reset(0, [0, 0, -50] + [0] * 9, armed=True)
    fleet.ws[0, [rec.C_PHI, rec.C_THETA, rec.C_PSI]] = np.radians([-10, 10, 10])
    fleet.step(100)
    before = fleet.state[0, 6:9].copy()
    assert np.abs(before).min() > math.radians(5)
    fleet.set_param(0, "SIM_BODY", 1)
    fleet.step(1)
    assert np.abs(fleet.state[0, 6:9] - before).max() < 0.01


def test_on_the_ground_the_quaternion_is_levelled_with_the_rest_of_the_state():
    fleet = Fleet(realistic())
    fleet.reset(0, [0, 0, -1, 0, 0, 0, 0.2, -0.1, 1.0, 0.5, 0.3, 0.0], armed=False)
    fleet.step(100)
    assert fleet.landed(0) and fleet.status(0) == rec.STATUS_OK
    heading = fleet.state[0, rec.PSI]
    assert np.array_equal(fleet.aux[0, rec.ATTITUDE_Q], quat_from_euler(0.0, 0.0, heading))
    fleet.arm(0)
    fleet.ws[0, [rec.C_PHI, rec.C_THETA, rec.C_PSI]] = (0.0, 0.0, heading)
    fleet.ws[0, rec.C_ZDOT] = -1.0
    fleet.step(200)  # takes off level: the attitude on the ground is the one it flies on from
    assert not fleet.landed(0) and fleet.state[0, rec.Z] < -0.5
    assert np.abs(fleet.state[0, 6:8]).max() < 1e-9


def test_the_paper_airframe_keeps_the_euler_body_and_realistic_has_the_quaternion_body():
    assert paper().plant.body == 0 and realistic().plant.body == 1
    assert Fleet(paper()).ws.shape[1] * 8 <= 1024
