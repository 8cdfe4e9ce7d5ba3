"""The simulator's own telemetry: a .tlog it records replays into attitude series equal to the
ATTITUDE messages it sent, and a RerunSink attached to it records the true state it flew."""

import numpy as np
import pytest

sim_mod = pytest.importorskip("quadsitl.autopilot.simulator")
tlog_mod = pytest.importorskip("quadsitl.mavlink.tlog")
protocol = pytest.importorskip("quadsitl.mavlink.protocol")

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from quadsitl.core import record as rec  # noqa: E402
from quadsitl.viz.readback import entities, series, verify  # noqa: E402
from quadsitl.viz.rerun_log import RerunSink  # noqa: E402
from quadsitl.viz.tlog import replay  # noqa: E402

GCS = ("127.0.0.1", 14550)


def test_sitl_tlog_replays_to_the_attitude_it_sent(tmp_path):
    tlog_path, live_path, out = tmp_path / "sim.tlog", tmp_path / "live.rrd", tmp_path / "replay.rrd"
    link = protocol.Link("gcs", remote=GCS)
    writer = tlog_mod.TlogWriter(tlog_path, epoch_s=1_700_000_000.0)
    link.on_bytes = writer.write
    sim = sim_mod.Simulator(sim_mod.SimOptions(start_altitude_m=5.0), [link])
    sink = RerunSink("save", live_path, block=10)
    sim.sinks.append(sink)
    row = sim.fleet.ws[0]
    row[rec.C_PHI], row[rec.C_THETA] = np.radians([-5.0, 5.0])  # something to see
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    sent, true_phi = [], []
    sim.announce()
    for _ in range(150):
        sim.step()
        true_phi.append((sim.t, sim.fleet.ws[0, rec.PHI]))
        for data, _addr in link.datagrams_to_send():
            for m in parser.parse_buffer(data) or []:
                if m.get_type() == "ATTITUDE":
                    sent.append((m.time_boot_ms / 1e3, m.roll, m.pitch, m.yaw))
    sink.close()
    writer.close()
    assert sink.error is None and len(sent) > 10

    tel, _where = replay(tlog_path, out=out)
    assert verify(out).returncode == 0
    assert {"plots/roll/actual", "world/vehicle/body"} <= entities(out)
    sent = np.array(sent)
    for j, ch in enumerate(("roll", "pitch", "yaw")):
        t, v = series(out, f"plots/{ch}/actual")
        assert np.allclose(t, sent[:, 0], rtol=0, atol=1e-9)
        assert np.array_equal(v, np.degrees(sent[:, 1 + j])), ch

    t, phi = series(live_path, "plots/roll/actual")
    true_phi = np.array(true_phi)
    assert np.allclose(t, true_phi[:, 0], atol=1e-9)
    assert np.array_equal(phi, np.degrees(true_phi[:, 1]))


def test_the_live_recording_shows_the_estimate_beside_the_truth_with_its_1sigma_band(tmp_path):
    """A vehicle with simulated sensors: plots/<channel>/estimate is the filter's estimate of now,
    plots/<channel>/estimate_1sigma the estimate − σ and + σ with σ = √P; the paper vehicle has neither."""
    from quadsitl.core.params import realistic
    from quadsitl.viz import layout as L

    path = tmp_path / "live.rrd"
    sim = sim_mod.Simulator(sim_mod.SimOptions(config=realistic(), start_altitude_m=5.0), [])
    sink = RerunSink("save", path, block=10)
    sim.sinks.append(sink)
    x_est, sig_x, bias_true, bias_est = [], [], [], []
    for _ in range(60):
        sim.step()
        a = sim.fleet.aux[0]
        x_est.append(a[rec.EO_X])
        sig_x.append(np.sqrt(a[rec.EK_P0 + 6 * (rec.EKF_N + 1)]))
        bias_true.append(a[rec.SN_BG_X : rec.SN_BA_Z + 1].copy())
        bias_est.append(a[rec.EK_BGX : rec.EK_BAZ + 1].copy())
    sink.close()
    assert sink.error is None
    names = entities(path)
    for entity, _col, _scale, _name in L.ESTIMATE_SERIES:
        assert {entity, L.sigma_entity(entity)} <= names, entity
    _t, x = series(path, "plots/x/estimate")
    _t, band = series(path, "plots/x/estimate_1sigma")
    _t, truth = series(path, "plots/x/actual")
    assert np.array_equal(x, x_est) and not np.array_equal(x, truth)
    assert band.shape == (60, 2) and np.allclose(band[:, 1] - band[:, 0], 2 * np.array(sig_x))
    assert np.all(band[:, 0] < x) and np.all(x < band[:, 1])
    for ch in ("vx", "vy"):
        assert series(path, f"plots/{ch}/estimate")[1].shape == (60,)
        assert series(path, f"plots/{ch}/estimate_1sigma")[1].shape == (60, 2)
    # The biases: the sensors' true ones beside the filter's, gyro in deg/s, accelerometer in m/s².
    bias_true, bias_est = np.array(bias_true), np.array(bias_est)
    for j, (panel, scale) in enumerate((("plots/gyro_bias", np.degrees(1.0)), ("plots/accel_bias", 1.0))):
        _t, truth = series(path, f"{panel}/actual")
        _t, est = series(path, f"{panel}/estimate")
        _t, band = series(path, f"{panel}/estimate_1sigma")
        assert np.allclose(truth, bias_true[:, 3 * j : 3 * j + 3] * scale), panel
        assert np.allclose(est, bias_est[:, 3 * j : 3 * j + 3] * scale), panel
        assert band.shape == (60, 6) and np.all(band[:, 0::2] < band[:, 1::2]), panel
        assert np.all(np.abs(truth[-1] - est[-1]) < 4 * (band[-1, 1::2] - band[-1, 0::2]) / 2), panel

    paper = tmp_path / "paper.rrd"
    sim = sim_mod.Simulator(sim_mod.SimOptions(start_altitude_m=5.0), [])
    sink = RerunSink("save", paper, block=10)
    sim.sinks.append(sink)
    for _ in range(20):
        sim.step()
    sink.close()
    assert series(paper, "plots/x/actual")[1].size == 20 and series(paper, "plots/x/estimate")[1].size == 0
    assert series(paper, "plots/vx/actual")[1].size == 20
    for panel in ("gyro_bias", "accel_bias"):
        for kind in ("actual", "estimate", "estimate_1sigma"):
            assert series(paper, f"plots/{panel}/{kind}")[1].size == 0, (panel, kind)
