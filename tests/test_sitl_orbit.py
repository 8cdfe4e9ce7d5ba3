"""PX4's DO_ORBIT and ArduCopter's CIRCLE in memory: radius, speed, direction, yaw behaviour, centre,
ORBIT_EXECUTION_STATUS (quadsitl/autopilot/orbit.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec
from test_sitl_core import cmd, make, set_param

NAN = math.nan
TOLERANCE_M = 0.5  # the distance from the centre once on the circle (stated in docs/sitl.md)


def orbit(c, radius, speed, yaw=NAN, lat=NAN, lon=NAN, alt=NAN):
    return cmd(c, M.MAV_CMD_DO_ORBIT, radius, speed, yaw, NAN, lat, lon, alt)


def track(sim, net, seconds, centre):
    """(distance from centre, bearing from centre, heading) every 0.1 s."""
    w = sim.fleet.ws[0]
    out = []
    for _ in range(round(seconds / 0.1)):
        net.run(0.1)
        dn, de = w[rec.X] - centre[0], w[rec.Y] - centre[1]
        out.append((math.hypot(dn, de), math.atan2(de, dn), w[rec.PSI]))
    return np.array(out)


def angular_rate(samples):
    return (np.unwrap(samples[:, 1])[-1] - np.unwrap(samples[:, 1])[0]) / (0.1 * (len(samples) - 1))


def test_px4_orbit_about_the_vehicle_at_its_radius_and_speed_facing_the_centre():
    sim, net, c = make(start_altitude_m=10)
    assert orbit(c, 15.0, 3.0) == 0  # centre NaN: where the vehicle is
    assert sim.vehicles[0].mode.name == "ORBIT"
    net.run(30.0)  # join the circle
    s = track(sim, net, 20.0, (0.0, 0.0))
    assert np.abs(s[:, 0] - 15.0).max() < TOLERANCE_M
    assert angular_rate(s) == pytest.approx(3.0 / 15.0, rel=0.02)  # clockwise: positive in NED
    to_centre = s[:, 1] + math.pi
    assert np.abs(np.remainder(s[:, 2] - to_centre + math.pi, 2 * math.pi) - math.pi).max() < math.radians(5)
    assert abs(sim.fleet.ws[0][rec.Z] + 10.0) < 0.2


def test_px4_orbit_negative_radius_is_counter_clockwise_and_speed_is_limited_by_the_radius():
    sim, net, c = make(start_altitude_m=10)
    assert orbit(c, -4.0, 10.0, 3) == 0  # front tangent; sqrt(3 m/s^2 * 4 m) = 3.46 m/s at most
    assert sim.vehicles[0].orbit.speed == pytest.approx(-math.sqrt(12.0))
    net.run(30.0)
    s = track(sim, net, 10.0, (0.0, 0.0))
    assert angular_rate(s) == pytest.approx(-math.sqrt(12.0) / 4.0, rel=0.03)
    assert np.abs(s[:, 0] - 4.0).max() < TOLERANCE_M


def test_px4_orbit_centre_and_altitude_from_the_command_and_execution_status():
    sim, net, c = make(start_altitude_m=10)
    home = sim.telemetry[0].home
    centre = home.offset(30.0, 10.0)
    c.send(M.MAVLink_command_int_message(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_ORBIT, 0, 0,
                                         10.0, 2.0, 0, NAN, round(centre.lat_deg * 1e7),
                                         round(centre.lon_deg * 1e7), 20.0))
    assert c.take("COMMAND_ACK")[0].result == 0
    net.run(60.0)
    c.take()
    s = track(sim, net, 10.0, (30.0, 10.0))
    assert np.abs(s[:, 0] - 10.0).max() < TOLERANCE_M
    assert abs(sim.fleet.ws[0][rec.Z] + 20.0) < 0.3
    status = c.take("ORBIT_EXECUTION_STATUS")
    assert 15 <= len(status) <= 25  # 2 Hz over 10 s
    last = status[-1]
    assert last.radius == pytest.approx(10.0) and last.frame == M.MAV_FRAME_GLOBAL
    assert (last.x, last.y) == (round(centre.lat_deg * 1e7), round(centre.lon_deg * 1e7))
    assert last.z == pytest.approx(home.alt_m + 20.0, abs=0.01)


def test_px4_orbit_is_refused_on_the_ground_and_hold_ends_it():
    sim, net, c = make()
    assert orbit(c, 10.0, 2.0) == M.MAV_RESULT_TEMPORARILY_REJECTED
    sim, net, c = make(start_altitude_m=10)
    assert orbit(c, 10.0, 2.0) == 0
    net.run(5.0)
    assert cmd(c, 176, 129, 4, 3) == 0  # AUTO_LOITER
    w = sim.fleet.ws[0]
    net.run(10.0)
    here = (w[rec.X], w[rec.Y])
    net.run(5.0)
    assert math.dist(here, (w[rec.X], w[rec.Y])) < 0.3


def test_ardupilot_rejects_do_orbit_and_circle_mode_flies_circle_radius_at_circle_rate():
    sim, net, c = make("ardupilot", start_altitude_m=10)
    assert orbit(c, 10.0, 2.0) == M.MAV_RESULT_UNSUPPORTED
    set_param(c, "CIRCLE_RADIUS", 800)  # cm
    set_param(c, "CIRCLE_RATE", -15)  # counter-clockwise
    assert cmd(c, 176, 1, 7) == 0  # CIRCLE: the centre 8 m ahead (north)
    net.run(30.0)
    s = track(sim, net, 20.0, (8.0, 0.0))
    assert np.abs(s[:, 0] - 8.0).max() < TOLERANCE_M
    assert angular_rate(s) == pytest.approx(math.radians(-15.0), rel=0.02)


def test_ardupilot_circle_rate_is_limited_by_the_centripetal_acceleration():
    sim, net, c = make("ardupilot", start_altitude_m=10)
    set_param(c, "CIRCLE_RADIUS", 500)
    set_param(c, "CIRCLE_RATE", 90)
    assert cmd(c, 176, 1, 7) == 0
    assert sim.vehicles[0].orbit.speed == pytest.approx(math.sqrt(2.5 * 5.0))  # WPNAV_ACCEL 2.5 m/s^2
