"""The map of a flight (metres over home: track, home, waypoints, fence) in the rerun view and as the
PNG of `quadsitl view FILE --map`; waypoints from the mission a live vehicle holds and from a
.tlog's MISSION_ITEM_INT messages."""

from __future__ import annotations

import struct

import matplotlib.image as mpimg
import numpy as np
import pytest
from mission_helpers import item, upload, wp
from pymavlink.dialects.v20 import ardupilotmega as M
from test_sitl_core import make

from quadsitl.cli import main
from quadsitl.runtime.cli import _fleet_view
from quadsitl.autopilot.telemetry import Home
from quadsitl.viz import plan as plan_mod
from quadsitl.viz.readback import component, entities, verify
from quadsitl.viz.rerun_log import RerunSink
from quadsitl.viz.tlog import read_tlog

HOME = Home(47.397742, 8.545594, 488.0)
WAYPOINTS = [(10.0, 0.0), (10.0, 15.0), (-5.0, 15.0)]
FENCE = [(-20.0, -20.0), (30.0, -20.0), (30.0, 30.0), (-20.0, 30.0)]


def _positions(path, entity) -> list[np.ndarray]:
    t, vals = component(path, entity, "Points2D:positions")
    return t, [np.array(v, dtype=float).reshape(-1, 2) for v in vals]


def _strips(path, entity):
    t, vals = component(path, entity, "LineStrips2D:strips")
    return t, [[np.array(s, dtype=float).reshape(-1, 2) for s in v] for v in vals]


def _fence_items(sim=None, geo=None):
    """A 4-vertex inclusion polygon and a 5 m exclusion circle at (0, 10)."""
    def at(seq, cmd, n, e, p1):
        if sim is not None:
            return item(sim, seq, cmd, n, e, 0.0, (p1, 0, 0, 0), frame=M.MAV_FRAME_GLOBAL_INT,
                        mission_type=M.MAV_MISSION_TYPE_FENCE)
        g = geo.offset(n, e)
        return M.MAVLink_mission_item_int_message(
            1, 1, seq, M.MAV_FRAME_GLOBAL_INT, cmd, 0, 1, p1, 0, 0, 0,
            round(g.lat_deg * 1e7), round(g.lon_deg * 1e7), 0.0, M.MAV_MISSION_TYPE_FENCE)

    items = [at(k, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, n, e, 4) for k, (n, e) in enumerate(FENCE)]
    items.append(at(4, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 0.0, 10.0, 5.0))
    return items


def _check_plan(waypoints, strips):
    assert np.allclose(waypoints, plan_mod.to_view(np.array(WAYPOINTS)), atol=0.01)
    polygon, circle = strips
    assert np.allclose(polygon[:-1], plan_mod.to_view(np.array(FENCE)), atol=0.01)
    assert np.allclose(polygon[-1], polygon[0])  # closed
    radius = np.hypot(*(circle - plan_mod.to_view(np.array([[0.0, 10.0]]))).T)
    assert np.allclose(radius, 5.0, atol=0.01)


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_the_live_map_shows_the_mission_and_fence_the_vehicle_holds(tmp_path, personality):
    sim, net, c = make(personality, start_altitude_m=5.0)
    path = tmp_path / "live.rrd"
    sink = RerunSink("save", path, block=10, **_fleet_view(sim))
    sim.sinks.append(sink)
    net.run(0.5)
    t_upload = sim.t
    # ArduPilot's item 0 is home (what a ground station uploads there), not a waypoint.
    first = 1 if personality == "ardupilot" else 0
    items = [wp(sim, 0, 0.0, 0.0)] * first + [wp(sim, first + k, n, e)
                                              for k, (n, e) in enumerate(WAYPOINTS)]
    assert upload(c, items)[0].type == M.MAV_MISSION_ACCEPTED
    assert upload(c, _fence_items(sim), mission_type=M.MAV_MISSION_TYPE_FENCE)[0].type == 0
    net.run(0.5)
    sink.close()
    assert sink.error is None and verify(path).returncode == 0
    t, wps = _positions(path, "plan/waypoints")
    assert len(wps[0]) == 0 and t[0] < t_upload  # nothing before the upload
    _t, labels = component(path, "plan/waypoints", "Points2D:labels")
    assert list(labels[-1]) == [str(first + k) for k in range(len(WAYPOINTS))]
    _ts, fences = _strips(path, "plan/fence")
    _check_plan(wps[-1], fences[-1])
    _t, track = _strips(path, "plan/track")
    assert len(track[-1][0]) > 50  # the track grows with the flight
    assert {"plan/home", "plan/grid", "plan/scale", "plan/vehicle"} <= entities(path)


def test_a_fleet_draws_each_vehicle_in_its_own_colour_and_a_large_one_a_fleet_view(tmp_path):
    from quadsitl.viz.layout import MAX_DRAWN, VEHICLE_COLORS

    sim, net, _c = make(start_altitude_m=5.0, count=3)
    path = tmp_path / "fleet.rrd"
    sink = RerunSink("save", path, block=10, **_fleet_view(sim))
    sim.sinks.append(sink)
    net.run(0.3)
    sink.close()
    ents = entities(path)
    for sysid in (1, 2, 3):
        assert {f"world/v{sysid}/vehicle/body", f"plots/roll/v{sysid}/actual",
                f"plan/track/v{sysid}"} <= ents
    _t, styles = component(path, "plots/roll/v2/actual", "SeriesLines:colors")
    assert styles[0][0] == int.from_bytes(bytes(VEHICLE_COLORS[1]) + b"\xff", "big")
    _t, pos = component(path, "world/v3/vehicle", "Transform3D:translation")
    assert np.allclose(np.ravel(pos[-1])[:2], [0.0, 4.0], atol=0.05)  # its home is 2·2 m east of the first

    sim, net, _c = make(start_altitude_m=5.0, count=MAX_DRAWN + 2)
    path = tmp_path / "big.rrd"
    sink = RerunSink("save", path, block=10, **_fleet_view(sim))
    sim.sinks.append(sink)
    net.run(0.3)
    sink.close()
    ents = entities(path)
    assert {"world/fleet", "world/fleet_trails", "plan/fleet", "world/vehicle/body"} <= ents
    assert not any(e.startswith("world/v2/") for e in ents)
    _t, labels = component(path, "world/fleet", "Points3D:labels")
    assert list(labels[-1]) == [str(k) for k in range(1, MAX_DRAWN + 3)]


# --- from a .tlog ----------------------------------------------------------------------------

def _tlog(path, *, home=True, mission=True):
    """A PX4 flight: HOME_POSITION (home at local (1, 2)), a track, two mission uploads (the
    second replaces the first) and a fence; without home, GLOBAL_POSITION_INT places the origin."""
    veh = M.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = M.MAVLink(None, srcSystem=255, srcComponent=190)
    origin = HOME.offset(-1.0, -2.0)  # the local frame's origin: home is at (1, 2) in it
    frames, us = [], 1_700_000_000_000_000

    def put(m, mav):
        nonlocal us
        us += 1000
        frames.append(struct.pack(">Q", us) + m.pack(mav))

    put(M.MAVLink_heartbeat_message(2, 12, 129, 0, 4, 3), veh)
    if home:
        put(M.MAVLink_home_position_message(round(HOME.lat_deg * 1e7), round(HOME.lon_deg * 1e7),
                                            488000, 1.0, 2.0, 0.0, [1, 0, 0, 0], 0, 0, 0), veh)
    if mission:
        for items in ([(50.0, 50.0)], WAYPOINTS):
            put(M.MAVLink_mission_count_message(1, 1, len(items), 0), gcs)
            for k, (n, e) in enumerate(items):
                g = HOME.offset(n, e)
                put(M.MAVLink_mission_item_int_message(
                    1, 1, k, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0,
                    0, 0, round(g.lat_deg * 1e7), round(g.lon_deg * 1e7), 10.0, 0), gcs)
        fence = _fence_items(geo=HOME)
        put(M.MAVLink_mission_count_message(1, 1, len(fence), M.MAV_MISSION_TYPE_FENCE), gcs)
        for m in fence:
            put(m, gcs)
    for k in range(60):  # local track: from home to the first waypoint and on
        n, e = 1.0 + 0.15 * k, 2.0 + 0.1 * k
        put(M.MAVLink_local_position_ned_message(1000 + 50 * k, n, e, -5.0, 0, 0, 0), veh)
        g = origin.offset(n, e)
        put(M.MAVLink_global_position_int_message(1000 + 50 * k, round(g.lat_deg * 1e7),
                                                  round(g.lon_deg * 1e7), 493000, 5000, 0, 0, 0, 0), veh)
    path.write_bytes(b"".join(frames))
    return path


@pytest.mark.parametrize("home", [True, False])
def test_a_tlog_gives_the_last_mission_and_fence_over_home(tmp_path, home):
    tel = read_tlog(_tlog(tmp_path / "f.tlog", home=home))
    plan = tel.plan()
    assert plan.labels == ["0", "1", "2"]
    track = tel.track_ne()
    if home:  # HOME_POSITION: home at local (1, 2), so the track starts at home
        _check_plan(plan_mod.to_view(plan.waypoints), [plan_mod.to_view(plan_mod.outline(s))
                                                       for s in plan.fence])
        assert np.allclose(track[0], [0.0, 0.0])
    else:  # the local origin, placed by GPS, is home: everything 1 m south, 2 m west of it
        assert np.allclose(plan.waypoints, np.array(WAYPOINTS) + [1.0, 2.0], atol=0.02)
        assert np.allclose(track[0], [1.0, 2.0])


def _count(img, color, tol=0.1):
    return int((np.abs(img[..., :3] - np.array(color) / 255).max(axis=-1) <= tol).sum())


def test_view_map_writes_the_png_and_the_recording_has_the_map(tmp_path, capsys):
    log = _tlog(tmp_path / "flight.tlog")
    assert main(["view", str(log), "--map", "--out", str(tmp_path / "flight.rrd")]) == 0
    out = capsys.readouterr().out
    png = tmp_path / "flight.map.png"
    assert f"map: {png}" in out
    img = mpimg.imread(png)
    assert img.shape[:2] == (800, 800)
    assert _count(img, plan_mod.WAYPOINT) > 100
    assert _count(img, plan_mod.FENCE_IN) > 300 and _count(img, plan_mod.FENCE_OUT) > 100
    _t, wps = _positions(tmp_path / "flight.rrd", "plan/waypoints")
    _t2, fences = _strips(tmp_path / "flight.rrd", "plan/fence")
    _check_plan(wps[-1], fences[-1])

    # Without a mission in the log: no waypoint and no fence drawn (the checks above then fail).
    bare = _tlog(tmp_path / "bare.tlog", mission=False)
    assert main(["view", str(bare), "--map", str(tmp_path / "bare.png")]) == 0
    img = mpimg.imread(tmp_path / "bare.png")
    assert _count(img, plan_mod.WAYPOINT) < 20 and _count(img, plan_mod.FENCE_IN) < 20
    assert not (tmp_path / "bare.rrd").exists()  # --map alone writes no recording
