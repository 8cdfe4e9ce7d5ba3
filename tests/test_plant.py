"""The plant of paper section 2: equations, allocation, ground contact, guards, motor model."""

import math

import numpy as np
import pytest

from quadsitl.core import kernel
from quadsitl.model import rigid_body
from quadsitl.core import record as rec
from quadsitl.core.airframe import QUAD_PLUS, allocation_matrix, mixing_matrix
from quadsitl.core.fleet import Fleet
from quadsitl.core.params import Config, Gains, paper, realistic

G = 9.81


def hover_fleet(integrator="euler", z=-5.0):
    f = Fleet(paper(), integrator=integrator)
    f.reset(0, [0, 0, z] + [0] * 9, armed=True)
    return f


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_hover_equilibrium_stays_put(integrator):
    f = hover_fleet(integrator)
    f.step(10_000)
    s = f.state[0]
    expected = np.array([0, 0, -5.0] + [0.0] * 9)
    assert np.abs(s - expected).max() <= 1e-12
    assert f.status(0) == rec.STATUS_OK
    assert not f.landed(0)


def test_pure_moment_gives_hand_derived_angular_acceleration():
    w = np.zeros(rec.WIDTH)
    from quadsitl.core.fleet import write_params

    write_params(w, paper(), 0.01)
    state = [0.0] * 12
    d = rigid_body.derivatives_for(w, *state, 1.25 * G, 0.1, -0.2, 0.05)
    assert d[9] == pytest.approx(0.1 / 0.0232)
    assert d[10] == pytest.approx(-0.2 / 0.0232)
    assert d[11] == pytest.approx(0.05 / 0.0468)
    assert abs(d[5]) < 1e-14  # hover thrust cancels gravity (to rounding of m·g/m)
    # Gyroscopic coupling, no moment: ṗ = (Iyy − Izz)/Ixx · q·r.
    state[10], state[11] = 1.0, 2.0
    d = rigid_body.derivatives_for(w, *state, 0.0, 0.0, 0.0, 0.0)
    assert d[9] == pytest.approx((0.0232 - 0.0468) / 0.0232 * 2.0)
    assert d[5] == pytest.approx(G)


def test_tilted_thrust_accelerates_as_section_2_4():
    w = np.zeros(rec.WIDTH)
    from quadsitl.core.fleet import write_params

    write_params(w, paper(), 0.01)
    phi, theta, psi, T, m = 0.1, -0.2, 0.3, 15.0, 1.25
    d = rigid_body.derivatives_for(w, 0, 0, 0, 0, 0, 0, phi, theta, psi, 0, 0, 0, T, 0, 0, 0)
    # The same acceleration from the rotation matrix: a = g·e3 + R·(−T e3)/m, R = Rz(ψ)Ry(θ)Rx(φ).
    cz, sz, cy, sy, cx, sx = (math.cos(psi), math.sin(psi), math.cos(theta), math.sin(theta),
                              math.cos(phi), math.sin(phi))
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    a = np.array([0, 0, G]) + (Rz @ Ry @ Rx) @ np.array([0, 0, -T]) / m
    assert np.allclose(d[3:6], a, atol=1e-12)


def test_allocation_matches_conventions_and_mixing_inverts_it():
    kt, kq, l = 6e-6, 1e-7, 0.265
    A = allocation_matrix(kt, kq, l)
    rng = np.random.default_rng(1)
    for _ in range(20):
        w2 = rng.uniform(0, 1e6, 4)
        T, M1, M2, M3 = A @ w2
        assert T == pytest.approx(kt * w2.sum())
        assert M1 == pytest.approx(l * kt * (w2[1] - w2[3]))
        assert M2 == pytest.approx(l * kt * (w2[0] - w2[2]))
        assert M3 == pytest.approx(kq * (w2[0] + w2[2] - w2[1] - w2[3]))
    assert np.allclose(A @ mixing_matrix(kt, kq, l), np.eye(4), atol=1e-12)
    assert np.allclose(mixing_matrix(kt, kq, l) @ A, np.eye(4), atol=1e-9)
    assert [m.spin for m in QUAD_PLUS] == [1, -1, 1, -1]


def test_kernel_mixer_equals_the_inverse_allocation_matrix():
    # Realistic actuators with no lag or delay: applied inputs are A·mix(u), rotors = sqrt(mix(u)).
    cfg = realistic()
    import dataclasses

    cfg = dataclasses.replace(cfg, plant=dataclasses.replace(cfg.plant, motor_tau_s=0.0,
                                                             motor_delay_s=0.0))
    f = Fleet(cfg)
    f.reset(0, [0, 0, -5, 0, 0, 0, 0.02, -0.01, 0.01, 0, 0, 0], armed=True)
    f.step(1)
    w = f.ws[0]
    p = cfg.plant
    pid = w[rec.PID_ROLL : rec.PID_ZVEL + 3].reshape(4, 3).sum(axis=1)
    u_cmd = np.array([p.mass_kg * p.gravity_m_s2 - pid[3], pid[0], pid[1], pid[2]])
    w2 = mixing_matrix(p.kt, p.kq, p.arm_length_m) @ u_cmd
    assert np.allclose(f.rotor_speeds(0), np.sqrt(w2), rtol=1e-12)
    assert np.allclose(w[rec.U_T : rec.U_M3 + 1], u_cmd, rtol=1e-9, atol=1e-12)


def test_rotor_speed_limits_and_first_order_lag_with_delay():
    cfg = realistic()  # tau = 0.03 s, delay = 0.01 s (1 step), limit on
    f = Fleet(cfg)
    f.reset(0, [0, 0, -5] + [0] * 9, armed=False)
    f.arm(0)
    ws = f.ws[0]
    ws[rec.C_MODE] = rec.MODE_COLLECTIVE
    ws[rec.C_THRUST] = 1000.0  # far beyond T_max: every rotor saturates at Ω_max
    omax = cfg.plant.omega_max_rad_s
    alpha = 1 - math.exp(-0.01 / 0.03)
    f.step(1)
    assert np.all(f.rotor_speeds(0) == 0.0)  # the command is still in the delay line
    f.step(1)
    assert np.allclose(f.rotor_speeds(0), alpha * omax)
    f.step(1)
    assert np.allclose(f.rotor_speeds(0), alpha * omax + alpha * (omax - alpha * omax))
    f.step(200)
    assert np.all(f.rotor_speeds(0) <= omax)
    assert f.ws[0, rec.U_T] == pytest.approx(cfg.plant.thrust_max_n, rel=1e-9)


def test_ground_contact_rests_on_z_zero_and_reports_landed():
    f = Fleet(paper())
    f.reset(0, [0, 0, -1.0] + [0] * 9, armed=False)
    assert not f.landed(0)
    f.step(200)
    s = f.state[0]
    assert s[2] == 0.0 and s[5] == 0.0
    assert f.landed(0)
    # Armed on the ground with hover thrust it stays landed; more thrust lifts it off.
    f.arm(0)
    f.ws[0, rec.C_ZDOT] = 0.0
    f.step(100)
    assert abs(f.state[0, 2]) < 1e-9
    f.ws[0, rec.C_ZDOT] = -1.0
    f.step(100)
    assert f.state[0, 2] < -0.5 and not f.landed(0)


def test_euler_singularity_guard_stops_with_a_status_not_nan():
    f = Fleet(Config(gains=Gains(*([0.0] * 12))))
    f.reset(0, [0, 0, -50, 0, 0, 0, 0.0, math.radians(80), 0, 0, 2.0, 0.0], armed=True)
    f.step(500)
    assert f.status(0) == rec.STATUS_SINGULAR
    assert np.all(np.isfinite(f.state[0]))
    frozen = f.state[0].copy()
    f.step(10)
    assert np.array_equal(f.state[0], frozen)


def test_non_finite_state_is_contained():
    f = hover_fleet()
    f.ws[0, rec.C_ZDOT] = math.inf
    f.step(5)
    assert f.status(0) == rec.STATUS_NONFINITE
    assert np.all(np.isfinite(f.state[0]))


def test_batch_of_n_equals_n_single_runs():
    rng = np.random.default_rng(7)
    n = 16
    import dataclasses

    configs = [dataclasses.replace(paper(), plant=dataclasses.replace(
        paper().plant, mass_kg=float(rng.uniform(1.1, 1.4)), ixx_kgm2=float(rng.uniform(0.015, 0.03))))
        for _ in range(n)]
    for integrator in ("euler", "rk4"):
        batch = Fleet(configs, integrator=integrator)
        singles = [Fleet(c, integrator=integrator) for c in configs]
        for i in range(n):
            x0 = [0, 0, -5] + list(rng.normal(0, 0.05, 9))
            cmd = rng.normal(0, 0.2, 4)
            for f, j in ((batch, i), (singles[i], 0)):
                f.reset(j, x0, armed=True)
                f.ws[j, [rec.C_PHI, rec.C_THETA, rec.C_PSI, rec.C_ZDOT]] = cmd
        batch.step(300)
        for i in range(n):
            singles[i].step(300)
            assert np.array_equal(batch.ws[i], singles[i].ws[0])


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_one_call_of_n_steps_leaves_every_column_as_n_single_ticks(integrator):
    """A call of n steps keeps what one tick hands the next in locals and writes the outputs nothing
    reads back (the ideal mixer's rotor speeds, the P, I, D terms) for its last tick, or the tick that
    stops a vehicle: every column must still end as n single ticks leave it — both airframes, every
    mode combination (outer loop, rates, collective), anti-windup, disarmed, moving and landed
    vehicles, and vehicles stopped mid-call."""
    rng = np.random.default_rng(3)
    configs = [paper(), realistic(), Config(gains=Gains(*([0.0] * 12)))] * 22
    one_call, one_by_one = (Fleet(configs, integrator=integrator) for _ in range(2))
    for i in range(len(configs)):
        x0 = [0, 0, -5] + list(rng.normal(0, 0.05, 9))
        if i % 3 == 2:
            x0[7], x0[10] = math.radians(80), 2.0  # no gains: pitches into the singularity guard
        commands = rng.normal(0, 0.3, rec.C_MODE - rec.C_PHI)  # attitude, rates, ż, thrust, targets
        commands[rec.C_THRUST - rec.C_PHI] = rng.uniform(5.0, 20.0)
        mode = 0 if i < 18 else float(rng.integers(0, 64))  # every combination of the mode bits
        awu = i >= 18 and rng.random() < 0.4
        for f in (one_call, one_by_one):
            f.reset(i, x0, armed=i % 17 != 16)
            f.ws[i, rec.C_PHI : rec.C_MODE] = commands
            f.ws[i, rec.C_MODE] = mode
            if awu:
                f.ws[i, [rec.G_AWU, rec.G_M_MAX, rec.G_MZ_MAX]] = (1.0, 0.5, 0.2)
    for f in (one_call, one_by_one):
        f.ws[0, rec.C_ZDOT] = 1e308 * 1e10  # +inf: non-finite on its first tick
        f.ws[4, rec.C_ZDOT] = 8.0  # descends onto the ground
    one_call.step(120)
    for _ in range(120):
        for w, aux in zip(one_by_one.ws, one_by_one.aux):
            kernel.tick(w, aux, one_by_one.dt, kernel.INTEGRATORS[integrator])
    stopped = {one_call.status(i) for i in range(len(configs))}
    assert {rec.STATUS_OK, rec.STATUS_SINGULAR, rec.STATUS_NONFINITE} <= stopped
    assert one_call.ws[4, rec.S_LANDED] == 1.0
    assert np.array_equal(one_call.ws, one_by_one.ws, equal_nan=True)


def _open_loop_error(integrator, dt, horizon=1.0):
    """Gains all zero: T = m·g and M = 0 held, a torque-free tumbling body with tilted thrust."""
    cfg = Config(gains=Gains(*([0.0] * 12)))
    x0 = [0, 0, -100, 1.0, -0.5, 0.2, 0.3, -0.2, 0.5, 0.8, -0.6, 1.1]

    def final(step_dt, integ):
        f = Fleet(cfg, dt=step_dt, integrator=integ)
        f.reset(0, x0, armed=True)
        f.step(round(horizon / step_dt))
        return f.state[0].copy()

    ref = final(1e-4, "rk4")
    return np.abs(final(dt, integrator) - ref).max()


@pytest.mark.parametrize("integrator,order", [("euler", 1), ("rk4", 4)])
def test_observed_convergence_order(integrator, order):
    dts = [0.04, 0.02, 0.01]
    errs = [_open_loop_error(integrator, dt) for dt in dts]
    observed = [math.log2(errs[i] / errs[i + 1]) for i in range(len(errs) - 1)]
    assert all(abs(o - order) < 0.25 for o in observed), observed


def test_yaw_error_is_wrapped():
    f = Fleet(paper())
    f.reset(0, [0, 0, -5, 0, 0, 0, 0, 0, math.radians(-179), 0, 0, 0], armed=True)
    f.ws[0, rec.C_PSI] = math.radians(179)
    f.step(1)
    # The short way round is −2°, not +358°.
    assert f.ws[0, rec.E_YAW] == pytest.approx(math.radians(-2))
    assert f.ws[0, rec.PID_YAW] == pytest.approx(0.8 * math.radians(-2))


def test_output_limits_and_anti_windup():
    import dataclasses

    gains = dataclasses.replace(paper().gains, roll_i=0.5, moment_max_nm=0.05, anti_windup=1)
    f = Fleet(dataclasses.replace(paper(), gains=gains))
    f.reset(0, [0, 0, -50] + [0] * 9, armed=True)
    f.ws[0, rec.C_PHI] = math.radians(-30)
    f.step(1)
    assert f.ws[0, rec.U_M1] == pytest.approx(-0.05)  # clamped to the limit
    for _ in range(30):  # in calls of 10 ticks, as a batch steps
        f.step(10)
        # The integral term alone never exceeds the limit: KI·Σe·dt is clamped, so no wind-up.
        assert abs(gains.roll_i * f.ws[0, rec.I_ROLL]) <= 0.05 + 1e-12
        assert abs(f.ws[0, rec.U_M1]) <= 0.05 + 1e-12
    # Without anti-windup the same integral keeps growing past the limit.
    g2 = dataclasses.replace(gains, anti_windup=0)
    f2 = Fleet(dataclasses.replace(paper(), gains=g2))
    f2.reset(0, [0, 0, -50] + [0] * 9, armed=True)
    f2.ws[0, rec.C_PHI] = math.radians(-30)
    f2.step(50)
    assert abs(g2.roll_i * f2.ws[0, rec.I_ROLL]) > 0.05
