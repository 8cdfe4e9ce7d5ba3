"""The air (docs/environment.md): body drag on the realistic airframe, inside the quaternion body's
derivatives, and the wind in ArduPilot SITL's terms. Physics checked against the drag law, each
with its tolerance stated; each checker also shown to tell the law from its absence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadsitl.core import record as rec
from quadsitl.core.fleet import Fleet
from quadsitl.core.params import paper
from quadsitl.core.params import realistic as _realistic_with_sensors
from quadsitl.model import environment
from tests.test_sitl_core import att_target, cmd, make, set_param



def realistic():
    """The realistic airframe flying on the truth: these tests check the air's physics, which the
    estimator's small errors (tests/test_estimation.py) would only blur."""
    return _realistic_with_sensors().replace_param("SIM_SENSORS", 0)


G = 9.81


def terminal_speed(lin, quad, force):
    """The speed at which c1·v + c2·v² balances force."""
    return (-lin + math.sqrt(lin * lin + 4.0 * quad * force)) / (2.0 * quad)


def collective(config, thrust_fraction, seconds, state=None, integrator="rk4"):
    """A vehicle level at 50 m flown at collective thrust (the attitude loop holding level): its
    row after `seconds`."""
    f = Fleet(config, dt=0.01, integrator=integrator)
    f.reset(0, state or [0, 0, -50, 0, 0, 0, 0, 0, 0, 0, 0, 0], armed=True)
    w = f.ws[0]
    w[rec.C_MODE] = rec.MODE_COLLECTIVE
    w[rec.C_THRUST] = thrust_fraction * config.plant.thrust_max_n
    f.step(round(seconds / 0.01))
    return w


def test_terminal_climb_speed_is_the_drag_law():
    """Thrust 0.75 (MAVSDK's offboard_attitude example): T − m·g = c1·v + c2·v² at the terminal
    climb speed; within 0.5 % after 15 s. Without drag the same climb keeps accelerating."""
    c = realistic()
    v_law = terminal_speed(c.air.drag_lin_z, c.air.drag_quad_z,
                           0.75 * c.plant.thrust_max_n - c.plant.mass_kg * G)
    w = collective(c, 0.75, 15.0)
    assert -w[rec.VZ] == pytest.approx(v_law, rel=0.005)
    assert w[rec.AIRSPEED] == pytest.approx(v_law, rel=0.005)  # still air: airspeed is the speed
    no_drag = c.replace_param("SIM_DRAG_LIN_Z", 0.0).replace_param("SIM_DRAG_QUAD_Z", 0.0)
    assert -collective(no_drag, 0.75, 15.0)[rec.VZ] > 3 * v_law  # the checker fails there


def test_offboard_attitude_thrust_075_saturates_over_mavlink():
    """As MAVSDK's offboard_attitude example flies it (OFFBOARD, level, thrust 0.75, 12 s): the
    climb rate levels off at the drag law's, instead of 52 m/s."""
    sim, net, c = make(config=realistic(), start_altitude_m=5, integrator="rk4")
    cfg = sim.vehicles[0].config
    v_law = terminal_speed(cfg.air.drag_lin_z, cfg.air.drag_quad_z,
                           0.75 * cfg.plant.thrust_max_n - cfg.plant.mass_kg * G)
    c.send(att_target(thrust=0.75))
    assert cmd(c, 176, 129, 6, 0) == 0
    speeds = []
    for _ in range(12 * 20):
        c.send(att_target(thrust=0.75))
        net.run(0.05)
        speeds.append(-sim.vehicles[0].row[rec.VZ])
    assert speeds[-1] == pytest.approx(v_law, rel=0.02)  # 2 %: 12 s is ~5 time constants
    assert abs(speeds[-1] - speeds[-40]) < 0.1  # levelled off (the last 2 s)


def test_paper_airframe_has_no_drag_and_wind_moves_it_not():
    """The paper's equations are drag-free: a wind set on the paper airframe changes no bit of its
    flight (and the simulator says so, test_wind_on_the_paper_airframe_is_reported)."""
    still = collective(paper(), 0.6, 3.0, integrator="euler")
    windy = collective(paper().replace_param("SIM_WIND_SPD", 8.0), 0.6, 3.0, integrator="euler")
    assert (still[rec.STATE] == windy[rec.STATE]).all()
    assert windy[rec.WIND_N] == pytest.approx(8.0 * (1 - math.exp(-3.0 / 5.0)), rel=0.01)


def wind_config(speed=5.0, from_deg=0.0, **params):
    c = realistic().replace_param("SIM_WIND_SPD", speed).replace_param("SIM_WIND_DIR", from_deg)
    for name, value in params.items():
        c = c.replace_param(name, value)
    return c


def test_wind_direction_is_where_it_comes_from():
    """ArduPilot's SIM_WIND_DIR: the direction the wind comes from. 90 (from the east) moves the air
    west; SIM_WIND_DIR_Z 90 moves it up. After 10 SIM_WIND_TC the steady wind is the set one."""
    f = Fleet(wind_config(4.0, 90.0, SIM_WIND_TC=1.0))
    f.step(1000)
    assert f.ws[0, rec.WIND_N] == pytest.approx(0.0, abs=1e-9)
    assert f.ws[0, rec.WIND_E] == pytest.approx(-4.0, rel=1e-4)
    f = Fleet(wind_config(4.0, 90.0, SIM_WIND_TC=1.0, SIM_WIND_DIR_Z=90.0))
    f.step(1000)
    assert f.ws[0, rec.WIND_D] == pytest.approx(-4.0, rel=1e-4)


def test_level_attitude_without_outer_loop_drifts_downwind_to_the_wind_speed():
    """Level, altitude held by the ż loop, no position loop, 5 m/s from the north: the drag carries
    the vehicle south until it moves with the air; within 2 % of 5 m/s after 90 s (the slowest time
    constant, m/c1 = 12.5 s, leaves 0.1 %). With no drag it does not move at all."""
    f = Fleet(wind_config(), dt=0.01, integrator="rk4")
    f.reset(0, [0, 0, -30, 0, 0, 0, 0, 0, 0, 0, 0, 0], armed=True)
    f.step(9000)
    w = f.ws[0]
    assert w[rec.VX] == pytest.approx(-5.0, rel=0.02)
    assert abs(w[rec.VY]) < 0.05 and w[rec.AIRSPEED] < 0.1
    f = Fleet(wind_config(SIM_DRAG_LIN_XY=0.0, SIM_DRAG_QUAD_XY=0.0), dt=0.01, integrator="rk4")
    f.reset(0, [0, 0, -30, 0, 0, 0, 0, 0, 0, 0, 0, 0], armed=True)
    f.step(9000)
    assert abs(f.ws[0, rec.VX]) < 0.05  # the checker fails there


def drag_tilt(config, wind):
    """The tilt that holds a vehicle still in a steady wind: the thrust balances weight and the
    drag on the air moving past it, D = c1·V + c2·V² (the body-x law at this small tilt)."""
    a = config.air
    return math.atan((a.drag_lin_xy * wind + a.drag_quad_xy * wind**2) / (config.plant.mass_kg * G))


def test_hover_in_hold_under_steady_wind_holds_position_and_tilts_into_it():
    """Hold at 10 m in 5 m/s from the north (set over the parameter protocol): after 60 s within 1 m
    of where it started, and pitched nose-down into the wind by the drag's angle (±20 %)."""
    sim, net, c = make(config=realistic(), start_altitude_m=10, integrator="rk4")
    w = sim.vehicles[0].row
    set_param(c, "SIM_WIND_DIR", 0.0)
    set_param(c, "SIM_WIND_SPD", 5.0)
    net.run(60.0)
    pitches, worst = [], 0.0
    for _ in range(200):
        net.run(0.1)
        pitches.append(w[rec.THETA])
        worst = max(worst, math.hypot(w[rec.X], w[rec.Y]), abs(w[rec.Z] + 10))
    assert worst < 1.0
    assert w[rec.WIND_N] == pytest.approx(-5.0, rel=1e-3)
    expected = drag_tilt(sim.vehicles[0].config, 5.0)
    assert -np.mean(pitches) == pytest.approx(expected, rel=0.2)


def test_hold_without_the_velocity_integral_is_blown_off_station():
    """The checker of the hover test fails on the P-P loop alone: the drag then needs a standing
    position error of D/(m·K_pos·K_vel) ≈ 2.5 m."""
    sim, net, c = make(config=realistic().replace_param("MPC_XY_VEL_I_ACC", 0.0), start_altitude_m=10,
                       integrator="rk4")
    set_param(c, "SIM_WIND_DIR", 0.0)
    set_param(c, "SIM_WIND_SPD", 5.0)
    net.run(60.0)
    assert math.hypot(sim.vehicles[0].row[rec.X], sim.vehicles[0].row[rec.Y]) > 1.0


def profiled_wind(heights, **params):
    """The steady wind (north, m/s) after 2 s of 10 m/s from the south, SIM_WIND_TC 0.1 s, on paper
    vehicles hovering at these heights (the air does not move them off them)."""
    c = paper().replace_param("SIM_WIND_SPD", 10.0).replace_param("SIM_WIND_DIR", 180.0)
    for name, value in {"SIM_WIND_TC": 0.1, **params}.items():
        c = c.replace_param(name, value)
    f = Fleet(c, n=len(heights), dt=0.01)
    for i, h in enumerate(heights):
        f.reset(i, [0, 0, -h, 0, 0, 0, 0, 0, 0, 0, 0, 0], armed=True)
    f.step(200)
    return f.ws[:, rec.WIND_N]


def test_wind_height_profile_is_ardupilots():
    """SIM_WIND_T (ArduPilot SITL's SITL_State::_simulator_servos): 0 scales the speed by
    √(h/SIM_WIND_T_ALT) below SIM_WIND_T_ALT, 2 adds (h − SIM_WIND_T_ALT)·SIM_WIND_T_COEF, never
    below 0; 1 the same at every height (within 1e-6 m/s, after 20 SIM_WIND_TC). The square-root
    law's checker fails on the uniform wind. ArduPilot's default is 0, PX4's 1."""
    heights = np.array([2.0, 15.0, 30.0, 60.0, 90.0])
    sqrt_law = 10.0 * np.sqrt(np.minimum(heights / 30.0, 1.0))
    assert profiled_wind(heights, SIM_WIND_T=0, SIM_WIND_T_ALT=30.0) == pytest.approx(sqrt_law, abs=1e-6)
    assert profiled_wind(heights, SIM_WIND_T=1) != pytest.approx(sqrt_law, abs=1e-6)  # checker fails
    assert profiled_wind(heights, SIM_WIND_T=1) == pytest.approx(np.full(5, 10.0), abs=1e-6)
    linear = np.maximum(10.0 + (heights - 60.0) * 0.2, 0.0)  # 0 below 10 m
    assert profiled_wind(heights, SIM_WIND_T=2, SIM_WIND_T_COEF=0.2) == pytest.approx(linear, abs=1e-6)
    assert paper().for_personality("ardupilot").get_param("SIM_WIND_T") == 0
    assert paper().for_personality("px4").get_param("SIM_WIND_T") == 1


def test_turbulence_has_the_set_deviation_and_is_reproducible():
    """SIM_WIND_TURB (ArduPilot's) is the standard deviation of the vertical variation (±10 % over
    60 s of draws); the same seed gives the same air, another seed other air."""
    def vertical(seed):
        f = Fleet(wind_config(0.0, SIM_WIND_TURB=2.0, SIM_WIND_SEED=seed), dt=0.01)
        f.reset(0, [0, 0, -30, 0, 0, 0, 0, 0, 0, 0, 0, 0], armed=True)
        cols = [rec.column("WIND_D")]
        return f.record(6000, cols)[1:, 0, 0]
    a, b, other = vertical(1), vertical(1), vertical(2)
    assert np.std(a) == pytest.approx(2.0, rel=0.1)
    assert (a == b).all() and not (a == other).all()


def test_dryden_scales_are_mil_f_8785c():
    """At 1000 ft the low-altitude model meets the high-altitude one: σ_u = σ_w, L_u = L_w = 1000 ft;
    at 100 ft L_w = 100 ft, σ_w = 0.1·W20."""
    su, sw, lu, lw = environment.dryden_scales(1000 * 0.3048, 10.0)
    assert su == pytest.approx(sw) and lu == pytest.approx(304.8) and lw == pytest.approx(304.8)
    su, sw, lu, lw = environment.dryden_scales(100 * 0.3048, 10.0)
    assert sw == pytest.approx(1.0) and lw == pytest.approx(30.48)
    assert su == pytest.approx(1.0 / (0.177 + 0.0823) ** 0.4)
    assert lu == pytest.approx(30.48 / (0.177 + 0.0823) ** 1.2)


def test_dryden_turbulence_has_its_intensity():
    """SIM_TURB_MODEL 1, holding position at 30 m in 10 m/s: the vertical gusts' deviation is
    σ_w = 0.1·W20 = 1 m/s (±15 % over 600 s, some 200 correlation times L_w/V = 3 s); the horizontal
    ones' larger, σ_u = σ_w/(0.177 + 0.000823·h)^0.4."""
    f = Fleet(wind_config(10.0, SIM_TURB_MODEL=1, SIM_WIND_TC=0.1), dt=0.01, integrator="rk4")
    f.reset(0, [0, 0, -30, 0, 0, 0, 0, 0, 0, 0, 0, 0], armed=True)
    f.ws[0, rec.C_MODE] = rec.MODE_POS_XY | rec.MODE_POS_Z
    f.ws[0, rec.C_Z] = -30.0
    out = f.record(60000, [rec.column("WIND_D"), rec.column("WIND_E")])[1:, 0]
    assert np.std(out[:, 0]) == pytest.approx(1.0, rel=0.15)
    su = environment.dryden_scales(30.0, 10.0)[0]
    assert np.std(out[:, 1]) == pytest.approx(su, rel=0.25)  # across the wind, L_u/V ≈ 15 s


def dryden_rho(r, second_order):
    """The Dryden autocorrelation at r correlation times L/V: e^(−r) along the wind (first-order),
    e^(−r)·(1 − r/2) across it and down (MIL-F-8785C's v and w, second-order)."""
    return np.exp(-r) * (1.0 - r / 2.0) if second_order else np.exp(-r)


def autocorrelation_error(rho, lag, n, m):
    """The standard error of the estimate mean(y_t·y_(t+lag))/σ² over n times of m independent
    vehicles, for a Gaussian process of autocorrelation rho(j) at j ticks (Isserlis: the products'
    covariance at j ticks apart is ρ_j² + ρ_(j+lag)·ρ_(j−lag))."""
    j = np.arange(-(n - 1), n)
    terms = (1.0 - np.abs(j) / n) * (rho(j) ** 2 + rho(j + lag) * rho(j - lag))
    return math.sqrt(terms.sum() / (n * m))


def dryden_fits(y, sigma, tau_ticks, second_order, lags=(0.5, 1.0, 2.0, 3.0)):
    """Whether y (ticks × vehicles, stationary) has the Dryden variance σ² and autocorrelation at
    these lags (in correlation times), each within 4 of its standard errors under that model."""
    rho = lambda j: dryden_rho(np.abs(j) / tau_ticks, second_order)  # noqa: E731
    n, m = y.shape
    y = y / sigma
    var_se = math.sqrt(2.0) * autocorrelation_error(rho, 0, n, m)
    fits = abs(np.mean(y * y) - 1.0) < 4 * var_se
    for r in lags:
        k = round(r * tau_ticks)
        estimate = np.mean(y[: n - k] * y[k:])
        fits &= abs(estimate - rho(k)) < 4 * autocorrelation_error(rho, k, n - k, m)
    return bool(fits)


def test_dryden_v_and_w_have_the_second_order_spectra():
    """SIM_TURB_MODEL 1 on 400 vehicles at 10 ft in 40 m/s (the paper airframe, which the air does
    not move, so each sees the same scales): after 8 correlation times of the slower axis, across
    the wind (v) and down (w) the turbulence has σ² and MIL-F-8785C's second-order autocorrelation
    e^(−r)·(1 − r/2) at r = ½, 1, 2, 3 correlation times L/V, each within 4 standard errors of the
    estimate (computed from that model). Along the wind (u, the first-order shaping, with v's σ and
    L) the same test fails, and passes its own e^(−r)."""
    speed, dt, m = 40.0, 0.01, 400
    c = (paper().replace_param("SIM_WIND_SPD", speed).replace_param("SIM_TURB_MODEL", 1)
         .replace_param("SIM_WIND_TC", 0.1).replace_param("SIM_WIND_DIR", 180.0))  # air moves north
    f = Fleet(c, n=m, dt=dt)
    for i in range(m):
        f.reset(i, [0, 0, -3.0, 0, 0, 0, 0, 0, 0, 0, 0, 0], armed=True)
    su, sw, lu, lw = environment.dryden_scales(3.0, speed)
    tau_v, tau_w = lu / speed / dt, lw / speed / dt  # correlation times, in ticks
    f.step(round(1.0 / dt + 8 * tau_v))  # the steady wind set (10 SIM_WIND_TC), then 8 L_v/V
    out = f.record(round(8 * tau_v), rec.columns("WIND_N", "WIND_E", "WIND_D"))
    u, v, w = out[..., 0] - speed, out[..., 1], out[..., 2]
    assert dryden_fits(v, su, tau_v, second_order=True)
    assert dryden_fits(w, sw, tau_w, second_order=True)
    assert dryden_fits(u, su, tau_v, second_order=False)
    assert not dryden_fits(u, su, tau_v, second_order=True)  # the checker fails on first order


def test_gust_is_one_minus_cosine_and_starts_when_set():
    """SIM_GUST_SPD set at some time: the wind then follows ½·A·(1 − cos 2πt/T) and is gone after T."""
    f = Fleet(realistic(), dt=0.01)
    f.reset(0, [0, 0, -30, 0, 0, 0, 0, 0, 0, 0, 0, 0], armed=True)
    f.step(300)
    f.set_param(0, "SIM_GUST_T", 2.0)
    f.set_param(0, "SIM_GUST_DIR", 270.0)  # from the west: the air moves east
    f.set_param(0, "SIM_GUST_SPD", 6.0)
    east = f.record(300, [rec.column("WIND_E")])[1:, 0, 0]
    t = np.arange(300) * 0.01
    law = np.where(t <= 2.0, 3.0 * (1 - np.cos(np.pi * t)), 0.0)
    assert np.abs(east - law).max() < 1e-9


def test_the_rerun_recording_carries_the_true_wind(tmp_path):
    from quadsitl.viz.readback import series
    from quadsitl.viz.rerun_log import RerunSink
    f = Fleet(wind_config(3.0, 270.0, SIM_WIND_TC=0.1), dt=0.01)
    f.reset(0, [0, 0, -10, 0, 0, 0, 0, 0, 0, 0, 0, 0], armed=True)
    path = tmp_path / "wind.rrd"
    east = []
    with RerunSink("save", path, block=7) as sink:
        for k in range(1, 51):
            f.step()
            sink.on_tick(k * f.dt, f, 0)
            east.append(f.ws[0, rec.WIND_E])
    _t, wind = series(path, "plots/wind")
    assert wind.shape == (50, 3) and np.array_equal(wind[:, 1], east) and east[-1] > 2.9


def test_vfr_hud_airspeed_is_the_air_relative_speed():
    """Hovering in Hold in 5 m/s: VFR_HUD airspeed ≈ 5 m/s while groundspeed ≈ 0."""
    sim, net, c = make(config=realistic(), start_altitude_m=10, integrator="rk4")
    set_param(c, "SIM_WIND_TC", 0.1)
    set_param(c, "SIM_WIND_SPD", 5.0)
    net.run(30.0)
    c.take()
    net.run(1.0)
    hud = c.take("VFR_HUD")[-1]
    assert hud.airspeed == pytest.approx(5.0, abs=0.2) and hud.groundspeed < 0.2


def test_wind_on_the_paper_airframe_is_reported():
    """The paper airframe has no drag: a wind set on it is said to have no effect (STATUSTEXT),
    once; on the realistic airframe nothing is said."""
    sim, net, c = make()
    set_param(c, "SIM_WIND_SPD", 5.0)
    set_param(c, "SIM_WIND_DIR", 90.0)
    texts = [m.text for m in c.take("STATUSTEXT")]
    assert texts.count("Wind has no effect: SIM_BODY 0 has no drag") == 1
    sim, net, c = make(config=realistic())
    set_param(c, "SIM_WIND_SPD", 5.0)
    assert not [m.text for m in c.take("STATUSTEXT") if "Wind" in m.text]


def test_a_scenario_timeline_schedules_a_gust():
    """A gust is a timeline entry like any parameter: from t = 1 s, 4 m/s from the west for 2 s
    pushes the level realistic vehicle east; before it, nothing moves, and without it nothing does."""
    from quadsitl.scenario import definition, runner

    def fly(*entries):
        table = {"duration": 4.0, "dt": 0.01, "airframe": "realistic", "integrator": "rk4",
                 "setpoint": [{"t": 0.0, "roll_deg": 0.0, "SIM_SENSORS": 0}, *entries]}  # on the truth
        return runner.run(definition.from_table(table, name="gust"))
    calm = fly()
    gust = fly({"t": 1.0, "SIM_GUST_T": 2.0, "SIM_GUST_DIR": 270.0, "SIM_GUST_SPD": 4.0})
    assert np.array_equal(calm.state[:101], gust.state[:101])
    assert gust.state[-1, 4] > 0.3 and abs(calm.state[-1, 4]) < 1e-6  # vy, m/s


def test_an_offline_scenario_says_when_its_wind_cannot_move_the_vehicle(tmp_path, capsys):
    """Offline, as the SITL's STATUSTEXT: a wind on the paper airframe (set in [params] or by a
    timeline entry) is said to have no effect, once, from when it is set; its flight is the
    still-air flight bit for bit. On the realistic airframe nothing is said."""
    from quadsitl.cli import main

    def fly(text, name, top=""):
        path = tmp_path / f"{name}.toml"
        path.write_text(f'duration = 1.0\n{top}[[setpoint]]\nt = 0\nroll_deg = 5\n{text}')
        assert main(["scenario", str(path), "--out", str(tmp_path / name), "--no-figure",
                     "--no-recording"]) == 0
        notes = [line for line in capsys.readouterr().err.splitlines() if "note:" in line]
        return notes, (tmp_path / name / "trajectory.csv").read_text()

    still = fly("", "still")
    assert still[0] == []
    notes, windy = fly("[params]\nSIM_WIND_SPD = 6.0\n", "windy")
    assert notes == ["quadsitl scenario: note: Wind has no effect: SIM_BODY 0 has no drag (from t = 0 s): "
                     "the wind is computed and recorded, but the vehicle flies as in still air"]
    assert windy == still[1]
    late = fly("[[setpoint]]\nt = 0.5\nSIM_GUST_SPD = 3.0\n", "gust")[0]
    assert len(late) == 1 and "(from t = 0.5 s)" in late[0]
    assert fly("[params]\nSIM_WIND_SPD = 6.0\n", "realistic", 'airframe = "realistic"\n')[0] == []


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_wind_messages_report_the_true_wind(personality):
    """On SET_MESSAGE_INTERVAL, WIND_COV (px4) or WIND (ardupilot) carries the true wind: 5 m/s from
    the east (air moving west) and 1 m/s up (SIM_WIND_DIR_Z 11.3°), to float precision; the other
    autopilot's message is refused."""
    from tests.test_sitl_core import M

    sim, net, c = make(personality, config=realistic(), start_altitude_m=10, integrator="rk4")
    for name, value in (("SIM_WIND_TC", 0.1), ("SIM_WIND_DIR", 90.0), ("SIM_WIND_T", 1),
                        ("SIM_WIND_DIR_Z", math.degrees(math.atan2(1.0, 5.0))),
                        ("SIM_WIND_SPD", math.hypot(5.0, 1.0))):
        set_param(c, name, value)
    name, other = ("WIND_COV", "WIND") if personality == "px4" else ("WIND", "WIND_COV")
    assert cmd(c, 511, getattr(M, f"MAVLINK_MSG_ID_{name}"), 200000) == 0
    net.run(3.0)
    msg = c.take(name)[-1]
    row = sim.vehicles[0].row
    if personality == "px4":
        assert (msg.wind_x, msg.wind_y, msg.wind_z) == pytest.approx((0.0, -5.0, -1.0), abs=1e-5)
        assert (msg.wind_x, msg.wind_y) == pytest.approx((row[rec.WIND_N], row[rec.WIND_E]), abs=1e-5)
        assert msg.var_horiz == 0.0 and msg.wind_alt == pytest.approx(488.0 - row[rec.Z], abs=0.01)
    else:
        assert (msg.direction, msg.speed, msg.speed_z) == pytest.approx((90.0, math.hypot(5.0, 1.0), -1.0),
                                                                        abs=1e-4)
    assert cmd(c, 511, getattr(M, f"MAVLINK_MSG_ID_{other}"), 200000) != 0

