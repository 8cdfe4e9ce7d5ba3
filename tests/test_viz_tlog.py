"""`quadsitl view`: a .tlog made with pymavlink replays into a recording whose series equal the log."""

import math
import struct

import numpy as np
import pytest

from quadsitl.cli import main
from quadsitl.viz.geometry import euler_to_quat
from quadsitl.viz.readback import component, entities, series, verify
from quadsitl.viz.tlog import read_tlog


def _tlog(path, frames):
    """frames: (log time µs, packed MAVLink bytes) → a .tlog file."""
    with open(path, "wb") as f:
        for usec, data in frames:
            f.write(struct.pack(">Q", usec) + data)


def _make_log(path, version=2, autopilot=12, n=50):
    if version == 2:
        from pymavlink.dialects.v20 import ardupilotmega as dialect
    else:
        from pymavlink.dialects.v10 import ardupilotmega as dialect
    veh = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    t0_us = 1_700_000_000_000_000  # the log's wall clock
    boot0_ms = 5_000  # the vehicle's boot clock when the log starts
    frames, written = [], []
    hb = dict(type=2, autopilot=autopilot, base_mode=1 | 128, custom_mode=6 << 16,
              system_status=4)
    frames.append((t0_us, veh.heartbeat_encode(**hb).pack(veh)))
    for k in range(n):
        ms = boot0_ms + 20 * k
        us = t0_us + 20_000 * k + 300  # the log's clock runs independently of the boot clock
        roll, pitch, yaw = -0.17 * k / n, 0.17 * k / n, 0.2 * math.sin(k / 7)
        written.append((ms / 1e3, roll, pitch, yaw))
        frames.append((us, veh.attitude_encode(ms, roll, pitch, yaw, 0, 0, 0).pack(veh)))
        frames.append((us + 10, veh.local_position_ned_encode(
            ms, -0.05 * k, -0.04 * k, -5 + 0.02 * k, -0.1, -0.08, 1.0).pack(veh)))
        frames.append((us + 20, veh.global_position_int_encode(
            ms, 473977420 + k * 10, 85455940 + k * 10, 488000, 5000, 0, 0, 0, 0).pack(veh)))
        q = euler_to_quat(math.radians(-10), math.radians(10), math.radians(10))
        frames.append((us + 30, gcs.set_attitude_target_encode(
            0, 1, 1, 7, list(q), 0, 0, 0, 0.25).pack(gcs)))
    frames.append((t0_us + 20_000 * n, veh.statustext_encode(4, b"Failsafe: offboard lost").pack(veh)))
    hb["base_mode"] = 1
    frames.append((t0_us + 20_000 * n + 10, veh.heartbeat_encode(**hb).pack(veh)))
    _tlog(path, frames)
    return np.array(written)


@pytest.mark.parametrize("version", [2, 1])
def test_read_tlog_returns_what_was_written(tmp_path, version):
    path = tmp_path / "flight.tlog"
    written = _make_log(path, version=version)
    tel = read_tlog(path)
    assert tel.sysid == 1
    assert np.allclose(tel.attitude[:, 0], written[:, 0], atol=1e-9)
    assert np.array_equal(tel.attitude[:, 1:], written[:, 1:].astype(np.float32).astype(float))
    assert len(tel.position) == len(tel.global_position) == len(written)
    # Setpoints from the ground station are placed on the vehicle's clock via the log timestamps.
    assert np.allclose(tel.attitude_sp[:, 0], written[:, 0] + 30e-6, atol=1e-6)
    assert np.allclose(tel.attitude_sp[:, 5], 0.25)
    texts = [e[1] for e in tel.events]
    assert texts[0] == "armed" and texts[1].startswith("mode ")
    assert "Failsafe: offboard lost" in texts and texts[-1] == "disarmed"


def test_view_replays_attitude_equal_to_the_telemetry_sent(tmp_path):
    path, out = tmp_path / "flight.tlog", tmp_path / "flight.rrd"
    written = _make_log(path)
    assert main(["view", str(path), "--out", str(out)]) == 0
    assert verify(out).returncode == 0
    ents = entities(out)
    assert {"plots/roll/actual", "plots/roll/command", "plots/x/actual", "plots/zdot/actual",
            "world/vehicle", "world/vehicle/body", "world/vehicle/ghost", "world/trail",
            "map/vehicle", "events", "plots/setpoint/thrust"} <= ents
    sent = written[:, 1:].astype(np.float32).astype(float)  # ATTITUDE carries float32
    for j, ch in enumerate(("roll", "pitch", "yaw")):
        t, v = series(out, f"plots/{ch}/actual")
        assert np.allclose(t, written[:, 0], rtol=0, atol=1e-9)
        assert np.array_equal(v, np.degrees(sent[:, j])), ch
        _t, c = series(out, f"plots/{ch}/command")
        assert np.allclose(c, [-10, 10, 10][j], atol=1e-4)
    _t, x = series(out, "plots/x/actual")
    assert np.allclose(x, -0.05 * np.arange(len(written)), atol=1e-6)
    _t, ll = component(out, "map/vehicle", "GeoPoints:positions")
    assert ll[0][0] == pytest.approx([47.397742, 8.545594])
    _t, text = component(out, "events", "TextLog:text")
    assert ["Failsafe: offboard lost"] in text


def test_view_defaults_to_an_rrd_beside_the_log_and_rejects_missing_files(tmp_path, capsys):
    path = tmp_path / "a.tlog"
    _make_log(path, n=5)
    assert main(["view", str(path)]) == 0
    assert (tmp_path / "a.rrd").stat().st_size > 0
    assert "vehicle 1" in capsys.readouterr().out
    assert main(["view", str(tmp_path / "missing.tlog")]) == 2
