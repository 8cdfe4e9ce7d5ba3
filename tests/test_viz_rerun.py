"""rerun recordings, read back with rerun's own reader and CLI: entities exist, values equal the run."""

import io
import math

import numpy as np
import pytest

from quadsitl.core import record as rec
from quadsitl.core.fleet import Fleet
from quadsitl.scenario.definition import paper
from quadsitl.scenario.runner import run
from quadsitl.viz import layout as L
from quadsitl.viz.geometry import euler_to_quat, quat_to_euler, wxyz_to_xyzw
from quadsitl.viz import readback
from quadsitl.viz.readback import component, entities, series, verify
from quadsitl.viz.rerun_log import RerunSink, write_recording


@pytest.fixture(scope="module")
def paper_result():
    return run(paper())


@pytest.fixture(scope="module")
def paper_rrd(paper_result, tmp_path_factory):
    path = tmp_path_factory.mktemp("rrd") / "paper.rrd"
    write_recording(paper_result, path, events=[(0.0, "step commands applied")])
    return path


EXPECTED = {
    "world", "world/trail", "world/vehicle", "world/vehicle/body", "world/vehicle/body/arms",
    "world/vehicle/body/rotors", "world/vehicle/body/axes", "world/vehicle/ghost",
    "world/vehicle/ghost/arms", "events",
    *(entity for entity, *_ in L.SERIES),
}


def test_euler_quaternion_round_trip():
    rng = np.random.default_rng(1)
    e = rng.uniform([-3, -1.5, -3], [3, 1.5, 3], size=(100, 3))
    back = quat_to_euler(euler_to_quat(e[:, 0], e[:, 1], e[:, 2]))
    assert np.allclose(back, e, atol=1e-12)
    # Pure yaw of +90°: body x (nose) points east.
    w, x, y, z = euler_to_quat(0.0, 0.0, math.pi / 2)
    assert (w, x, y, z) == pytest.approx((math.sqrt(0.5), 0, 0, math.sqrt(0.5)))
    assert list(wxyz_to_xyzw([1.0, 2.0, 3.0, 4.0])) == [2.0, 3.0, 4.0, 1.0]


def test_offline_recording_verifies_and_has_every_entity(paper_rrd):
    r = verify(paper_rrd)
    assert r.returncode == 0, r.stdout + r.stderr
    assert EXPECTED <= entities(paper_rrd)


def test_offline_series_equal_the_simulated_values(paper_rrd, paper_result):
    res = paper_result
    t, roll = series(paper_rrd, "plots/roll/actual")
    assert np.allclose(t, res.t, rtol=0, atol=1e-9)  # the timeline is integer nanoseconds
    assert np.array_equal(roll, np.degrees(res.state[:, 6]))
    for entity, cols, scale, *_ in L.SERIES:
        t, v = series(paper_rrd, entity)
        rows = np.hstack([res.state, res.commands, res.inputs, res.rotor_speeds, res.pid])
        want = rows[:, cols] * scale
        assert np.allclose(v.reshape(want.shape), want, rtol=0, atol=0), entity
    # The vehicle's pose: translation = position (NED), attitude quaternion from the Euler angles.
    _t, tr = component(paper_rrd, "world/vehicle", "Transform3D:translation")
    assert np.allclose(np.array(tr)[:, 0], res.state[:, 0:3], atol=1e-5)  # float32 on the wire
    _t, q = component(paper_rrd, "world/vehicle/body", "Transform3D:quaternion")
    q = np.array(q)[:, 0]  # one quaternion per row
    want_q = wxyz_to_xyzw(euler_to_quat(res.state[:, 6], res.state[:, 7], res.state[:, 8]))
    assert np.allclose(q, want_q, atol=1e-6)
    _t, qc = component(paper_rrd, "world/vehicle/ghost", "Transform3D:quaternion")
    e = quat_to_euler(np.array(qc)[:, 0][:, [3, 0, 1, 2]])  # back to w, x, y, z
    assert np.allclose(np.degrees(e[-1]), [-10, 10, 10], atol=1e-4)
    _t, text = component(paper_rrd, "events", "TextLog:text")
    assert ["step commands applied"] in text


def test_the_paper_recording_has_the_velocity_truth_and_no_filter(paper_rrd, paper_result):
    """No sensors on the paper airframe: vx, vy truth only; no estimate, no bias values."""
    assert np.array_equal(series(paper_rrd, "plots/vx/actual")[1], paper_result.state[:, 3])
    assert np.array_equal(series(paper_rrd, "plots/vy/actual")[1], paper_result.state[:, 4])
    assert paper_result.bias_true is None and paper_result.bias_estimate is None
    for entity in ("plots/vx/estimate", "plots/gyro_bias/actual", "plots/gyro_bias/estimate",
                   "plots/accel_bias/actual", "plots/accel_bias/estimate_1sigma"):
        assert series(paper_rrd, entity)[1].size == 0, entity


def test_world_is_ned_and_the_airframe_is_quad_plus(paper_rrd):
    _t, vc = component(paper_rrd, "world", "ViewCoordinates:xyz")
    import rerun as rr

    assert list(vc[0][0]) == [5, 3, 2]  # x forward (north), y right (east), z down
    assert rr.ViewCoordinates.FRD.as_arrow_array().to_pylist()[0] == [5, 3, 2]
    _t, strips = component(paper_rrd, "world/vehicle/body/arms", "LineStrips3D:strips")
    tips = np.array([s[1] for s in strips[0]])
    l = paper().config.plant.arm_length_m
    # Motors 1 front (+x), 2 left (−y), 3 back (−x), 4 right (+y), in FRD.
    assert np.allclose(tips, [[l, 0, 0], [0, -l, 0], [-l, 0, 0], [0, l, 0]], atol=1e-6)
    _t, colors = component(paper_rrd, "world/vehicle/body/rotors", "Cylinders3D:colors")
    c = colors[0]
    assert c[0] == c[2] and c[1] == c[3] and c[0] != c[1]  # colour by spin direction


def _paper_fleet():
    f = Fleet(paper().config, dt=0.01)
    f.reset(0, [0, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0, 0], armed=True)
    w = f.ws[0]
    w[rec.C_PHI], w[rec.C_THETA], w[rec.C_PSI] = np.radians([-10.0, 10.0, 10.0])
    w[rec.C_ZDOT] = 1.0
    return f


def test_live_sink_saves_what_the_fleet_flew_with_throttle(tmp_path):
    path = tmp_path / "live.rrd"
    f = _paper_fleet()
    rows = []
    with RerunSink("save", path, every=3, block=7) as sink:
        sink.on_event(0.0, "armed")
        for k in range(1, 101):
            f.step()
            t = k * f.dt
            sink.on_tick(t, f, 0)
            if (k - 1) % 3 == 0:
                rows.append((t, f.ws[0, rec.PHI], f.ws[0, rec.W_1 : rec.W_1 + 4].copy()))
        sink.on_event(1.0, "offboard lost", level="WARN")
    assert sink.ticks_seen == 100 and sink.ticks_logged == 34 and sink.error is None
    assert verify(path).returncode == 0
    t, roll = series(path, "plots/roll/actual")
    assert np.allclose(t, [r[0] for r in rows], atol=1e-9)
    assert np.array_equal(roll, np.degrees([r[1] for r in rows]))
    _t, w = series(path, "plots/rotor_speeds")
    assert np.array_equal(w, np.array([r[2] for r in rows]))
    _t, text = component(path, "events", "TextLog:text")
    assert [v[0] for v in text] == ["armed", "offboard lost"]


def test_connect_without_a_viewer_reports_and_never_raises(tmp_path):
    msgs = io.StringIO()
    sink = RerunSink("connect", "rerun+http://127.0.0.1:9/proxy", messages=msgs)
    assert not sink.ok and "no rerun viewer is listening" in sink.error
    assert "continues without rerun logging" in msgs.getvalue()
    f = _paper_fleet()
    for k in range(5):
        f.step()
        sink.on_tick(k * 0.01, f, 0)  # no-ops, no exception
    sink.on_event(0.05, "still running")
    sink.close()
    # With a fallback file the run is recorded anyway.
    fb = tmp_path / "fallback.rrd"
    sink = RerunSink("connect", "rerun+http://127.0.0.1:9/proxy", fallback_save=fb,
                     messages=io.StringIO())
    assert sink.ok and sink.mode == "save"
    sink.on_tick(0.01, f, 0)
    sink.close()
    assert "plots/roll/actual" in entities(fb)


def test_spawn_without_a_display_reports_and_never_raises(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    msgs = io.StringIO()
    sink = RerunSink("spawn", 9, messages=msgs)  # port 9: nothing listens there
    if sink.ok:  # a platform without the display check
        sink.close()
        pytest.skip("this platform can spawn a viewer")
    assert "no display" in sink.error and "quadsitl: rerun:" in msgs.getvalue()
    sink.on_tick(0.0, _paper_fleet(), 0)
    sink.close()


def test_a_broken_fleet_row_disables_the_sink_instead_of_raising(tmp_path):
    msgs = io.StringIO()
    sink = RerunSink("save", tmp_path / "x.rrd", messages=msgs)
    sink.on_tick(0.0, object(), 0)  # not a Fleet
    assert not sink.ok and "logging failed" in sink.error
    sink.close()


def test_the_default_blueprint_is_saved_with_the_recording(paper_rrd):
    from rerun.chunk import RrdReader

    reader = RrdReader(paper_rrd)
    assert len(reader.blueprints()) == 1
    origins, names = set(), set()
    for chunk in reader.stream(store=reader.blueprints()[0]):
        d = readback.chunk_columns(chunk)
        origins.update(v[0] for v in d.get("ViewBlueprint:space_origin", []))
        names.update(v[0] for v in d.get("ContainerBlueprint:display_name", []))
    assert "Figure 1" in names
    assert {"Figure 1", "velocity, biases"} <= names
    assert {"world", "events", "plots/roll", "plots/pitch", "plots/yaw", "plots/x", "plots/y",
            "plots/zdot", "plots/vx", "plots/vy", "plots/gyro_bias", "plots/accel_bias", "plots/rotor_speeds", "plots/thrust", "plots/moments",
            "plots/pid/roll", "plots/pid/zvel"} <= origins


def test_rerun_option_parsing(tmp_path):
    import argparse

    from quadsitl.viz.rerun_log import add_rerun_option, parse_rerun_option, sink_from_option

    p = argparse.ArgumentParser()
    add_rerun_option(p)
    assert parse_rerun_option(p.parse_args([]).rerun) is None
    assert parse_rerun_option(p.parse_args(["--rerun", "spawn"]).rerun) == ("spawn", None)
    assert parse_rerun_option(["connect", "rerun+http://h:1/proxy"]) == ("connect",
                                                                        "rerun+http://h:1/proxy")
    for bad in (["save"], ["open", "x"], ["spawn", "abc"], ["save", "a", "b"]):
        with pytest.raises(ValueError):
            parse_rerun_option(bad)
    sink = sink_from_option(["save", str(tmp_path / "s.rrd")])
    assert sink.ok
    sink.close()
