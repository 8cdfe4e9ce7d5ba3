"""The geofence in memory: fence lists uploaded with the mission protocol, the circle and ceiling
about home, breach actions with their STATUSTEXT, arming checks and SYS_STATUS (quadsitl/autopilot/geofence.py)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from mission_helpers import item, upload
from test_sitl_core import cmd, make, set_param
from test_sitl_manual import texts

FENCE = M.MAV_MISSION_TYPE_FENCE
POLY_IN, POLY_OUT = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
CIRCLE_IN, CIRCLE_OUT = M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION


def polygon(sim, corners, command=POLY_IN, first=0):
    return [item(sim, first + k, command, n, e, 0.0, params=(len(corners), 0, 0, 0), mission_type=FENCE)
            for k, (n, e) in enumerate(corners)]


def circle(sim, seq, n, e, radius, command=CIRCLE_IN):
    return item(sim, seq, command, n, e, 0.0, params=(radius, 0, 0, 0), mission_type=FENCE)


def square(sim, half, first=0, command=POLY_IN, centre=(0.0, 0.0)):
    n0, e0 = centre
    return polygon(sim, [(n0 - half, e0 - half), (n0 + half, e0 - half), (n0 + half, e0 + half),
                         (n0 - half, e0 + half)], command, first)


def fly_north(c, sim, speed=3.0, seconds=20.0, until=None):
    """Fly north (px4: OFFBOARD velocity; ardupilot: GUIDED velocity) until `until()` or the time is up."""
    target = M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0b110111000111, 0, 0, 0, speed, 0, 0,
                                                             0, 0, 0, 0, 0)
    c.send(target)
    mode = (129, 6, 0) if sim.personality.name == "px4" else (1, 4)
    assert cmd(c, 176, *mode) == 0
    for _ in range(round(seconds / 0.1)):
        c.send(target)
        c.net.run(0.1)
        if until is not None and until():
            return


def mode(sim):
    return sim.vehicles[0].mode.name


def fence_bits(c):
    c.take()
    c.net.run(1.01)
    s = c.take("SYS_STATUS")[-1]
    bit = M.MAV_SYS_STATUS_GEOFENCE
    return bool(s.onboard_control_sensors_present & bit), bool(s.onboard_control_sensors_enabled & bit), \
        bool(s.onboard_control_sensors_health & bit)


# --- px4 ---------------------------------------------------------------------------------------------
def test_px4_polygon_inclusion_breach_holds_with_gf_action_default():
    sim, net, c = make(start_altitude_m=10)
    assert fence_bits(c) == (False, False, True)  # no fence: not present, "healthy"
    assert upload(c, square(sim, 30.0), FENCE)[0].type == 0
    assert fence_bits(c) == (True, True, True)
    c.take()
    fly_north(c, sim, until=lambda: mode(sim) != "OFFBOARD")
    assert mode(sim) == "AUTO_LOITER"  # GF_ACTION 2: Hold
    assert 30.0 < sim.fleet.ws[0][0] < 32.0  # at the edge, not before it
    assert "Geofence breached (inclusion zone): Hold" in texts(c)


@pytest.mark.parametrize("action, expected", [(3, "AUTO_RTL"), (5, "AUTO_LAND"), (1, "OFFBOARD")])
def test_px4_gf_action_chooses_the_action(action, expected):
    sim, net, c = make(start_altitude_m=10)
    set_param(c, "GF_ACTION", action)
    upload(c, [circle(sim, 0, 0, 0, 20.0)], FENCE)
    fly_north(c, sim, seconds=12.0)
    assert mode(sim) == expected
    if action == 1:
        assert "Geofence breached (inclusion zone): warning only" in texts(c)


def test_px4_max_hor_and_ver_dist_need_no_upload():
    sim, net, c = make(start_altitude_m=10)
    set_param(c, "GF_MAX_VER_DIST", 15.0)
    assert fence_bits(c)[1]
    c.take()
    assert cmd(c, 192, -1, 0, 0, math.nan, math.nan, math.nan, sim.telemetry[0].home.alt_m + 20) == 0  # goto 20 m
    net.run(15.0)
    assert mode(sim) == "AUTO_LOITER" and -sim.fleet.ws[0][2] < 16.0
    assert "Geofence breached (altitude): Hold" in texts(c)
    set_param(c, "GF_MAX_VER_DIST", 0.0)
    set_param(c, "GF_MAX_HOR_DIST", 25.0)
    set_param(c, "GF_ACTION", 3)
    fly_north(c, sim, seconds=15.0)
    assert mode(sim) == "AUTO_RTL"
    assert "Geofence breached (distance from home): Return" in texts(c)


def test_px4_exclusion_zone_and_any_inclusion_is_enough():
    sim, net, c = make(start_altitude_m=10)
    fence = square(sim, 10.0) + square(sim, 10.0, first=4, centre=(20.0, 0.0)) \
        + [circle(sim, 8, 26.0, 0.0, 2.0, CIRCLE_OUT)]
    assert upload(c, fence, FENCE)[0].type == 0
    fly_north(c, sim, seconds=30.0, until=lambda: mode(sim) != "OFFBOARD")
    # on from the first square into the second (PX4: inside either inclusion is inside), up to the
    # exclusion circle's edge at 24 m
    assert 24.0 < sim.fleet.ws[0][0] < 25.5
    assert "Geofence breached (exclusion zone): Hold" in texts(c)


def test_px4_refuses_arming_outside_the_fence_and_ignores_an_invalid_polygon():
    sim, net, c = make()
    assert upload(c, square(sim, 10.0, centre=(50.0, 0.0)), FENCE)[0].type == 0
    c.take()
    assert cmd(c, 400, 1) == M.MAV_RESULT_DENIED
    assert "Arming denied: vehicle outside geofence (inclusion zone)" in texts(c)
    bad = polygon(sim, [(0, 0), (10, 0)])  # two vertices
    assert upload(c, bad, FENCE)[0].type == 0
    c.take()
    assert cmd(c, 400, 1) == 0  # PX4 ignores it ("Geofence: ... ignored") and arms
    assert any(t.startswith("Geofence: polygon at item 0") for t in texts(c))


# --- ardupilot -----------------------------------------------------------------------------------------
def test_ardupilot_fence_needs_fence_enable_then_the_circle_about_home_rtls():
    sim, net, c = make("ardupilot", start_altitude_m=10)
    assert fence_bits(c) == (False, False, True)
    set_param(c, "FENCE_RADIUS", 40.0)
    fly_north(c, sim, seconds=18.0)
    assert mode(sim) == "GUIDED"  # FENCE_ENABLE 0: no fence
    sim, net, c = make("ardupilot", start_altitude_m=10)
    set_param(c, "FENCE_RADIUS", 40.0)
    set_param(c, "FENCE_ENABLE", 1)
    assert fence_bits(c) == (True, True, True)
    c.take()
    fly_north(c, sim, seconds=20.0, until=lambda: mode(sim) != "GUIDED")
    assert mode(sim) == "RTL"  # FENCE_ACTION 1
    assert 40.0 < sim.fleet.ws[0][0] < 42.0
    assert "Geofence breached (distance from home): Return" in texts(c)


def test_ardupilot_do_fence_enable_and_fence_type_and_action():
    sim, net, c = make("ardupilot", start_altitude_m=10)
    set_param(c, "FENCE_TYPE", 4)  # the uploaded zones only: the 300 m circle is off
    set_param(c, "FENCE_ACTION", 2)  # LAND
    assert upload(c, [circle(sim, 0, 0, 0, 20.0)], FENCE)[0].type == 0
    assert cmd(c, M.MAV_CMD_DO_FENCE_ENABLE, 1) == 0  # MAVProxy's `fence enable`
    fly_north(c, sim, seconds=12.0)
    assert mode(sim) == "LAND"


def test_ardupilot_must_be_inside_every_inclusion_zone():
    sim, net, c = make("ardupilot", start_altitude_m=10)
    set_param(c, "FENCE_ENABLE", 1)
    fence = square(sim, 10.0) + square(sim, 10.0, first=4, centre=(15.0, 0.0))
    assert upload(c, fence, FENCE)[0].type == 0
    fly_north(c, sim, seconds=20.0, until=lambda: mode(sim) != "GUIDED")
    assert 10.0 < sim.fleet.ws[0][0] < 12.0  # out of the first square: a breach, the second notwithstanding


def test_ardupilot_refuses_arming_with_an_invalid_polygon():
    sim, net, c = make("ardupilot")
    set_param(c, "FENCE_ENABLE", 1)
    assert upload(c, polygon(sim, [(0, 0), (10, 0)]), FENCE)[0].type == 0
    assert cmd(c, 176, 1, 4) == 0
    c.take()
    assert cmd(c, 400, 1) == M.MAV_RESULT_DENIED
    said = texts(c)
    assert "PreArm: Fence: polygon boundary invalid (polygon at item 0 is not 3 vertices)" in said, said
    set_param(c, "FENCE_TYPE", 3)  # polygons off: the rest of the fence is fine
    assert cmd(c, 400, 1) == 0


def test_sys_status_health_clears_while_breached():
    sim, net, c = make(start_altitude_m=10)
    set_param(c, "GF_ACTION", 1)  # warn only: it stays outside
    upload(c, [circle(sim, 0, 0, 0, 10.0)], FENCE)
    fly_north(c, sim, seconds=10.0)
    assert fence_bits(c) == (True, True, False)


# --- FENCE_STATUS ------------------------------------------------------------------------------------
def test_ardupilot_fence_status_at_1_hz_while_enabled_with_the_breach():
    sim, net, c = make("ardupilot", start_altitude_m=10)
    set_param(c, "FENCE_RADIUS", 30.0)
    set_param(c, "FENCE_ACTION", 0)  # report only: it stays outside
    c.take()
    net.run(3.0)
    assert c.take("FENCE_STATUS") == []  # FENCE_ENABLE 0: none
    set_param(c, "FENCE_ENABLE", 1)
    c.take()
    net.run(3.0)
    got = c.take("FENCE_STATUS")
    assert abs(len(got) - 3) <= 1 and (got[-1].breach_status, got[-1].breach_count) == (0, 0)
    fly_north(c, sim, seconds=14.0)
    s = c.take("FENCE_STATUS")[-1]
    assert (s.breach_status, s.breach_count, s.breach_type) == (1, 1, M.FENCE_BREACH_BOUNDARY)
    assert 3000 + 10000 < s.breach_time < 3000 + 17000  # ms since boot: when it crossed 30 m


def test_px4_sends_no_fence_status():
    sim, net, c = make(start_altitude_m=10)
    upload(c, [circle(sim, 0, 0, 0, 10.0)], FENCE)
    c.take()
    net.run(3.0)
    assert fence_bits(c)[0] and c.take("FENCE_STATUS") == []


def test_ardupilot_fence_radius_defaults_to_arducopters_300_m():
    sim, net, c = make("ardupilot")
    c.send(M.MAVLink_param_request_read_message(1, 1, b"FENCE_RADIUS", -1))
    assert c.take("PARAM_VALUE")[0].param_value == 300.0  # AC_FENCE_CIRCLE_RADIUS_DEFAULT
