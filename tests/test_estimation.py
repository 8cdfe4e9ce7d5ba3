"""The sensors and the extended Kalman filter in the loop (docs/estimation.md): the sensor models
alone, the filter fed perfect sensors, determinism, the truth switch, the accuracy on the paper
scenario, and the filter's consistency (NEES), which must fail when the filter is mistuned."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.stats import chi2

from quadsitl.core import quaternion as qt
from quadsitl.core import record as rec
from quadsitl.core.fleet import Fleet
from quadsitl.core.params import Config, Estimator, Sensors, paper, realistic
from quadsitl.scenario import definition, runner

DT = 0.01
HOVER = [0.0, 0.0, -5.0] + [0.0] * 9


def _config(base: Config | None = None, **sensors) -> Config:
    base = base or realistic()
    return dataclasses.replace(base, sensors=dataclasses.replace(base.sensors, enabled=1, **sensors))


def _perfect(base: Config | None = None, **more) -> Config:
    """Sensors without any error, the filter's delay the GNSS latency."""
    zero = dict(gyro_noise=0.0, gyro_bias_rw=0.0, gyro_bias_on=0.0, gyro_scale=0.0, acc_noise=0.0,
                acc_bias_rw=0.0, acc_bias_on=0.0, acc_scale=0.0, baro_noise=0.0, baro_drift=0.0,
                gps_h_noise=0.0, gps_v_noise=0.0, gps_vel_noise=0.0, mag_noise=0.0)
    return _config(base, **{**zero, **more})


def _hold(fleet: Fleet, i: int, x: float = 0.0, y: float = 0.0, z: float = -5.0) -> None:
    """Vehicle i airborne at (0, 0, −5) holding a position target through the outer loop."""
    fleet.reset(i, HOVER, armed=True)
    w = fleet.ws[i]
    w[rec.C_MODE] = rec.MODE_POS_XY | rec.MODE_POS_Z
    w[rec.C_X], w[rec.C_Y], w[rec.C_Z] = x, y, z


def _estimate(fleet: Fleet, i: int = 0) -> np.ndarray:
    return fleet.aux[i, rec.EO_X : rec.EO_X + 12]


# --- the sensors alone ---------------------------------------------------------------------------


def test_perfect_imu_at_rest_reads_zero_rates_and_gravity_up():
    f = Fleet(_perfect(), dt=DT)
    f.step(50)  # resting on the ground, disarmed
    a = f.aux[0]
    assert np.abs(a[rec.SN_GYR_X : rec.SN_GYR_X + 3]).max() < 1e-12
    assert a[rec.SN_ACC_X : rec.SN_ACC_X + 3] == pytest.approx([0.0, 0.0, -9.81], abs=1e-9)
    # The magnetometer of a level vehicle heading north reads the home field itself.
    s = Sensors()
    inc, dec = math.radians(s.mag_incl_deg), math.radians(s.mag_decl_deg)
    field = s.mag_strength * np.array([math.cos(inc) * math.cos(dec), math.cos(inc) * math.sin(dec),
                                       math.sin(inc)])
    assert a[rec.SN_MAG_X : rec.SN_MAG_X + 3] == pytest.approx(field, abs=1e-12)


def test_imu_noise_and_turn_on_bias_are_the_datasheets():
    """Over 20 000 samples at rest the gyro's mean is its turn-on bias (within its random walk) and
    its spread the noise density / √dt."""
    f = Fleet(_config(gyro_bias_rw=0.0, acc_bias_rw=0.0), dt=DT)
    out = f.record(20000, [rec.column(f"SN_GYR_{a}") for a in "XYZ"])[1:, 0, :]
    bias = f.aux[0, rec.SN_BG_X : rec.SN_BG_X + 3]
    s = Sensors()
    assert np.abs(bias).max() > 0.1 * s.gyro_bias_on  # a turn-on bias was drawn
    assert out.mean(axis=0) == pytest.approx(bias, abs=4 * s.gyro_noise / math.sqrt(DT) / 100)
    assert out.std(axis=0) == pytest.approx([s.gyro_noise / math.sqrt(DT)] * 3, rel=0.03)


def test_gps_arrives_at_its_rate_with_its_latency():
    """A noiseless GNSS on a vehicle climbing at 1 m/s: a fix every 1/SIM_GPS_RATE, and each tells
    where the vehicle was SIM_GPS_DELAY before it arrived."""
    f = Fleet(_perfect(gps_rate=5.0, gps_delay_s=0.15), dt=DT)
    f.reset(0, [0.0, 0.0, -5.0, 0.0, 0.0, -1.0] + [0.0] * 6, armed=False)
    cols = [rec.column("SN_GPS_NEW"), rec.column("SN_GPS_Z"), rec.Z]
    out = f.record(300, cols)[:, 0, :]
    arrivals = np.flatnonzero(out[:, 0])
    assert np.all(np.diff(arrivals) == 20)  # 5 Hz at 100 Hz
    for k in arrivals:
        assert out[k, 1] == pytest.approx(out[k - 15, 2], abs=1e-9)  # 0.15 s = 15 ticks earlier


# --- determinism -----------------------------------------------------------------------------------


def test_seeded_runs_are_bit_identical_and_a_vehicle_does_not_depend_on_n():
    def fly(n, seed=7):
        f = Fleet(dataclasses.replace(_config(), sensors=dataclasses.replace(_config().sensors, seed=seed)),
                  n=n, dt=DT)
        for i in range(n):
            _hold(f, i)
        f.step(300)
        return f

    a, b, c = fly(2), fly(2), fly(5)
    assert np.array_equal(a.ws, b.ws) and np.array_equal(a.aux, b.aux)
    assert np.array_equal(a.ws[1], c.ws[1]) and np.array_equal(a.aux[1], c.aux[1])
    assert not np.array_equal(a.ws[0, :12], a.ws[1, :12])  # vehicles have streams of their own
    assert not np.array_equal(a.ws[0, :12], fly(1, seed=8).ws[0, :12])  # and seeds differ


# --- the chain -----------------------------------------------------------------------------------


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
@pytest.mark.parametrize("body", [0, 1])
def test_the_filter_fed_perfect_sensors_follows_the_truth(body, integrator):
    """Perfect sensors: the filter's strapdown retraces the body's step, so the estimate stays on the
    truth while the vehicle flies a 20 m move (both bodies; with RK4 to centimetres: the filter
    integrates position as the explicit-Euler body does)."""
    base = dataclasses.replace(realistic(), plant=dataclasses.replace(realistic().plant, body=body))
    f = Fleet(_perfect(base), dt=DT, integrator=integrator)
    _hold(f, 0, x=20.0, y=-10.0, z=-8.0)
    tol = 1e-6 if integrator == "euler" else 0.05  # RK4: the filter steps as explicit Euler
    for _ in range(60):
        f.step(10)
        err = f.state[0, :9] - _estimate(f)[:9]
        assert np.abs(err).max() < tol, err
    assert f.state[0, 0] > 5.0  # it did move


def test_a_parameter_flies_the_truth_instead_bit_for_bit():
    """SIM_EST_TRUTH 1: the filter runs beside, the vehicle flies exactly as with perfect sensors."""
    truth = Fleet(dataclasses.replace(realistic(), sensors=Sensors(enabled=0)), dt=DT)
    beside = Fleet(_config(truth_control=1), dt=DT)
    on_estimate = Fleet(_config(), dt=DT)
    for f in (truth, beside, on_estimate):
        _hold(f, 0, x=3.0)
        f.step(400)
    assert np.array_equal(truth.ws[0, :12], beside.ws[0, :12])
    assert not np.array_equal(truth.ws[0, :12], on_estimate.ws[0, :12])
    assert np.abs(_estimate(beside) - beside.ws[0, :12])[:6].max() < 1.0  # the filter did run


def test_the_delayed_horizon_matters():
    """A filter that ignores the GNSS latency (EKF2_GPS_DELAY 0 against 110 ms) fuses every fix as
    if it were of now and is worse on a vehicle moving at 5 m/s than one that matches it."""

    def error(delay_ms):
        c = _perfect(gps_h_noise=0.0)
        c = dataclasses.replace(c, estimator=dataclasses.replace(c.estimator, gps_delay_ms=delay_ms))
        f = Fleet(c, dt=DT)
        f.reset(0, HOVER, armed=True)
        w = f.ws[0]
        w[rec.C_MODE] = rec.MODE_VEL_XY | rec.MODE_POS_Z
        w[rec.C_VX], w[rec.C_Z] = 5.0, -5.0
        errs = []
        for _ in range(100):
            f.step(10)
            errs.append(abs(f.state[0, 0] - _estimate(f)[0]))
        return max(errs[50:])

    assert error(110.0) < 1e-6
    assert error(0.0) > 0.05


# --- the filter is right ---------------------------------------------------------------------------


def test_rms_errors_on_the_paper_scenario_from_a_5_m_hover_on_the_realistic_airframe(tmp_path):
    """Issue 19's bounds: attitude ≤ 0.5°, horizontal position ≤ 1 m, velocity ≤ 0.2 m/s; the
    metrics carry them."""
    scenario = definition.load("examples/paper-realistic.toml")
    result = runner.run(scenario)
    est = result.metrics["estimation"]
    assert est["attitude_rms_deg"] <= 0.5
    assert est["horizontal_position_rms_m"] <= 1.0
    assert est["velocity_rms_m_s"] <= 0.2
    assert result.status == "ok"
    assert "estimation" not in runner.run(definition.paper()).metrics  # the paper: the truth


def _matched(gyro_factor: float = 1.0) -> Config:
    """Sensors whose every error the filter models (no scale error, no baro drift, GNSS height
    noise 1.5 × the horizontal), with in-flight gyro noise (vibration: PX4's EKF2_GYR_NOISE at
    100 Hz), and the filter tuned to them — its gyro noise × gyro_factor."""
    s = dataclasses.replace(realistic().sensors, gyro_noise=1.5e-3, gyro_scale=0.0, acc_scale=0.0,
                            baro_drift=0.0, gps_v_noise=0.75)
    per_sample = 1.0 / math.sqrt(DT)  # EKF2 takes noise per sample, the sensor a density
    e = Estimator(
        gyro_noise=gyro_factor * s.gyro_noise * per_sample, acc_noise=s.acc_noise * per_sample,
        gyro_bias_noise=s.gyro_bias_rw * per_sample, acc_bias_noise=s.acc_bias_rw * per_sample,
        gyro_bias_init=s.gyro_bias_on, acc_bias_init=s.acc_bias_on, gps_pos_noise=s.gps_h_noise,
        gps_vel_noise=s.gps_vel_noise, baro_noise=s.baro_noise, mag_noise=s.mag_noise)
    return dataclasses.replace(realistic(), sensors=s, estimator=e)


def consistent(config: Config, runs: int = 50, seconds: float = 60.0) -> tuple[bool, list[float]]:
    """The average NEES of attitude, velocity and position (9 degrees of freedom) over `runs` seeded
    hovers, every 5 s, against its two-sided 95 % χ² bounds: consistent if it is inside them at the
    end and at no fewer than 10 of the 12 checks (each check alone is a 95 % test: a consistent
    filter is outside now and then). The filter's state is of its delayed horizon, so it is compared
    with the truth of that instant."""
    f = Fleet(config, n=runs, dt=DT)
    for i in range(runs):
        _hold(f, i)
    lag = round(config.estimator.gps_delay_ms / 1000.0 / DT)
    history = []
    anees = []
    for k in range(1, round(seconds / DT) + 1):
        f.step(1)
        history.append((f.ws[:, :6].copy(), f.aux[:, rec.Q_W : rec.Q_W + 4].copy()))
        history = history[-lag - 1 :]
        if k % 500:
            continue
        x, q = history[0]
        nees = []
        for i in range(runs):
            a = f.aux[i]
            e = np.concatenate([
                qt.log(qt.mul(qt.conj(tuple(a[rec.EK_QW : rec.EK_QW + 4])), tuple(q[i]))),
                x[i, 3:6] - a[rec.EK_VX : rec.EK_VX + 3], x[i, 0:3] - a[rec.EK_X : rec.EK_X + 3]])
            p = a[rec.EK_P0 : rec.EK_P0 + rec.EKF_N ** 2].reshape(rec.EKF_N, rec.EKF_N)[:9, :9]
            nees.append(e @ np.linalg.solve(p, e))
        anees.append(float(np.mean(nees)))
    lo, hi = chi2.ppf(0.025, 9 * runs) / runs, chi2.ppf(0.975, 9 * runs) / runs
    inside = [lo <= v <= hi for v in anees]
    return inside[-1] and sum(inside) >= len(inside) - 2, anees


def test_the_filter_is_consistent_and_the_check_fails_with_a_gyro_noise_4x_too_small():
    ok, anees = consistent(_matched())
    assert ok, anees
    ok, anees = consistent(_matched(gyro_factor=0.25))
    assert not ok, anees


def test_the_paper_airframe_has_no_sensors():
    assert Fleet(paper()).aux.shape == (1, 0)


def test_the_recording_shows_the_estimate_beside_the_truth(tmp_path):
    from quadsitl.viz import layout as L
    from quadsitl.viz.readback import series
    from quadsitl.viz.rerun_log import write_recording

    result = runner.run(definition.load("examples/paper-realistic.toml"))
    path = write_recording(result, tmp_path / "r.rrd")
    for entity, col, scale, _name in L.ESTIMATE_SERIES:
        _t, v = series(path, entity)
        assert np.allclose(v.ravel(), result.estimate[:, col] * scale), entity
    _t, truth = series(path, "plots/roll/actual")
    _t, est = series(path, "plots/roll/estimate")
    assert not np.array_equal(truth.ravel(), est.ravel())
    # The 1σ band: the estimate ± √P of the error state (here position north, δp_x).
    _t, band = series(path, "plots/x/estimate_1sigma")
    sigma = result.estimate_sigma[:, 6]
    assert np.allclose(band, np.column_stack([result.estimate[:, 0] - sigma, result.estimate[:, 0] + sigma]))
    assert np.all(sigma > 0) and np.all(sigma < 1.0)
    # The biases: the sensors' true ones and the filter's, within 4σ of each other once it settled
    # (the vertical accelerometer bias sits near 3.7σ over this 2 s run); 5σ off is caught.
    settled = result.t >= result.t[-1] / 2
    for panel, e0, t0, ks, scale, _unit in L.BIAS_SERIES:
        _t, truth = series(path, f"{panel}/actual")
        _t, est = series(path, f"{panel}/estimate")
        _t, band = series(path, f"{panel}/estimate_1sigma")
        j = e0 - L.E_BIAS
        assert np.allclose(truth, result.bias_true[:, j : j + 3] * scale), panel
        assert np.allclose(est, result.bias_estimate[:, j : j + 3] * scale), panel
        sig = result.estimate_sigma[:, list(ks)] * scale
        assert np.allclose(band, np.stack([est - sig, est + sig], axis=2).reshape(-1, 6)), panel
        assert np.all(np.abs(truth - est)[settled] < 4 * sig[settled]), panel
        assert not np.any(np.abs(truth + 5 * sig - est)[settled] < 4 * sig[settled]), panel


def test_the_figure_draws_the_estimate_and_names_its_error(tmp_path, monkeypatch):
    from quadsitl.viz import figure

    labels, titles = [], []
    real_plot, real_suptitle = figure.plt.Axes.plot, figure.plt.Figure.suptitle
    monkeypatch.setattr(figure.plt.Axes, "plot",
                        lambda ax, *a, **k: labels.append(k.get("label")) or real_plot(ax, *a, **k))
    monkeypatch.setattr(figure.plt.Figure, "suptitle",
                        lambda f, text, **k: titles.append(text) or real_suptitle(f, text, **k))
    result = runner.run(definition.load("examples/paper-realistic.toml"))
    assert figure.write_figure(result, tmp_path / "f.png").stat().st_size > 10_000
    assert labels.count("estimate (EKF)") == 6 and "estimation error (RMS)" in titles[-1]
