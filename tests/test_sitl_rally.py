"""Rally points in memory: RTL goes to the one each autopilot picks (quadsitl/autopilot/rally.py)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from mission_helpers import item, upload
from test_sitl_core import cmd, make, set_param
from test_sitl_manual import texts

RALLY = M.MAV_MISSION_TYPE_RALLY


def rally_points(sim, *points):
    return [item(sim, k, M.MAV_CMD_NAV_RALLY_POINT, n, e, 15.0, params=(0, 0, 0, 0), mission_type=RALLY)
            for k, (n, e) in enumerate(points)]


def flown_to(sim, c, start, seconds=80.0):
    """RTL from `start` (north, east) at 10 m; where it landed, and what it said."""
    w = sim.fleet.ws[0]
    w[0], w[1] = start
    sim.vehicles[0].hold_position()
    c.take()
    rtl = (1, 6) if sim.personality.name == "ardupilot" else (129, 4, 5)
    assert cmd(c, 176, *rtl) == 0
    c.net.run(seconds)
    return (w[0], w[1]), texts(c)


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_rtl_goes_to_the_nearest_rally_point_and_lands_there(personality):
    sim, net, c = make(personality, start_altitude_m=10)
    set_param(c, "RTL_RETURN_ALT" if personality == "px4" else "RTL_ALT", 10.0 if personality == "px4" else 1000)
    assert upload(c, rally_points(sim, (60.0, 0.0), (100.0, 40.0)), RALLY)[0].type == 0
    landed_at, said = flown_to(sim, c, (80.0, 40.0))
    assert math.dist(landed_at, (100.0, 40.0)) < 1.0
    assert "RTL: landing at rally point 2" in said
    assert not sim.vehicles[0].armed


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_home_when_it_is_nearer_than_every_rally_point(personality):
    sim, net, c = make(personality, start_altitude_m=10)
    upload(c, rally_points(sim, (60.0, 0.0)), RALLY)
    landed_at, said = flown_to(sim, c, (10.0, 0.0), 40.0)
    assert math.dist(landed_at, (0.0, 0.0)) < 1.0 and "RTL: landing at home" in said


def test_px4_rtl_type_1_prefers_a_rally_point_and_2_goes_home():
    sim, net, c = make(start_altitude_m=10)
    set_param(c, "RTL_TYPE", 1)
    upload(c, rally_points(sim, (40.0, 0.0)), RALLY)
    landed_at, _ = flown_to(sim, c, (5.0, 0.0))
    assert math.dist(landed_at, (40.0, 0.0)) < 1.0
    sim, net, c = make(start_altitude_m=10)
    set_param(c, "RTL_TYPE", 2)
    upload(c, rally_points(sim, (40.0, 0.0)), RALLY)
    landed_at, _ = flown_to(sim, c, (35.0, 0.0))
    assert math.dist(landed_at, (0.0, 0.0)) < 1.0


def test_ardupilot_rally_incl_home_0_and_rally_limit_km():
    sim, net, c = make("ardupilot", start_altitude_m=10)
    set_param(c, "RALLY_INCL_HOME", 0)
    upload(c, rally_points(sim, (40.0, 0.0)), RALLY)
    landed_at, _ = flown_to(sim, c, (5.0, 0.0))
    assert math.dist(landed_at, (40.0, 0.0)) < 1.0  # home is not a rally point now
    sim, net, c = make("ardupilot", start_altitude_m=10)
    set_param(c, "RALLY_INCL_HOME", 0)
    set_param(c, "RALLY_LIMIT_KM", 0.02)  # 20 m: the rally point 35 m away is too far, home is closer
    upload(c, rally_points(sim, (40.0, 0.0)), RALLY)
    landed_at, _ = flown_to(sim, c, (5.0, 0.0))
    assert math.dist(landed_at, (0.0, 0.0)) < 1.0
