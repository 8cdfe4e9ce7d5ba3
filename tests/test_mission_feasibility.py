"""PX4's mission feasibility checks in memory (quadsitl/autopilot/mission_feasibility.py): the upload
is ACCEPTED, a STATUSTEXT says what fails, and AUTO_MISSION and MISSION_START are refused; the
ardupilot personality has no such checks."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from mission_helpers import item, texts, upload, wp
from test_sitl_core import cmd, make, set_param

PX4_MISSION = (129, 4, 4)
TAKEOFF, LAND = M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND


def try_mission(items, personality="px4", params=(), fence=None):
    """Upload items (and a fence) with params set; the MISSION_ACK result, the STATUSTEXTs, and the
    answers to AUTO_MISSION and to MISSION_START."""
    sim, net, c = make(personality)
    for name, value in params:
        set_param(c, name, value)
    if fence is not None:
        assert upload(c, fence(sim), mission_type=M.MAV_MISSION_TYPE_FENCE)[0].type == 0
    ack, _ = upload(c, items(sim))
    said = texts(c)
    mode = cmd(c, M.MAV_CMD_DO_SET_MODE, *PX4_MISSION)
    start = cmd(c, M.MAV_CMD_MISSION_START, 0, 0)
    return ack.type, said, mode, start


def refused(result, text):
    ack, said, mode, start = result
    assert ack == M.MAV_MISSION_ACCEPTED  # PX4 stores the mission, then refuses to fly it
    assert text in "".join(said), said  # a long text comes in 50-character chunks
    assert mode == M.MAV_RESULT_TEMPORARILY_REJECTED and start == M.MAV_RESULT_DENIED


def flown(result):
    ack, said, mode, start = result
    assert ack == M.MAV_MISSION_ACCEPTED and mode == M.MAV_RESULT_ACCEPTED and start == M.MAV_RESULT_ACCEPTED, said


def test_first_waypoint_farther_than_mis_dist_1wp_is_not_flown():
    refused(try_mission(lambda s: [wp(s, 0, 150.5, 0), wp(s, 1, 0, 0)], params=[("MIS_DIST_1WP", 100)]),
            "First waypoint too far away: 150m, 100 max")
    flown(try_mission(lambda s: [wp(s, 0, 90, 0), wp(s, 1, 0, 0)], params=[("MIS_DIST_1WP", 100)]))
    flown(try_mission(lambda s: [wp(s, 0, 150, 0)], params=[("MIS_DIST_1WP", 0)]))  # 0: no check


def test_waypoints_farther_apart_than_mis_dist_wps_are_not_flown():
    refused(try_mission(lambda s: [wp(s, 0, 50, 0), wp(s, 1, 50, 130.5)], params=[("MIS_DIST_WPS", 120)]),
            "Distance between waypoints too far: 130 meters, 120 max.")
    flown(try_mission(lambda s: [wp(s, 0, 50, 0), wp(s, 1, 50, 110)], params=[("MIS_DIST_WPS", 120)]))


def test_takeoff_must_come_first_and_climb_above_home():
    refused(try_mission(lambda s: [wp(s, 0, 10, 0), item(s, 1, TAKEOFF, alt=10.0)]),
            "Mission rejected: takeoff not first waypoint item")
    refused(try_mission(lambda s: [item(s, 0, TAKEOFF, alt=-2.0), wp(s, 1, 10, 0)]),
            "Mission rejected: Takeoff altitude below home altitude!")
    flown(try_mission(lambda s: [item(s, 0, TAKEOFF, alt=5.0), wp(s, 1, 10, 0)]))


def test_a_mission_starting_with_a_landing_is_not_flown_from_the_ground():
    refused(try_mission(lambda s: [item(s, 0, LAND, 10, 0)]), "Mission rejected: starts with landing")


@pytest.mark.parametrize("req,has,text", [
    (1, (LAND,), "Mission rejected: Takeoff waypoint required."),
    (2, (TAKEOFF,), "Mission rejected: Landing waypoint/pattern required."),
    (3, (TAKEOFF,), "Mission rejected: Takeoff or Landing item missing."),
    (4, (TAKEOFF,), "Mission rejected: Add Landing item or remove Takeoff."),
])
def test_mis_tko_land_req(req, has, text):
    def plan(s):
        out = [item(s, 0, TAKEOFF, alt=10.0)] if TAKEOFF in has else []
        out.append(wp(s, len(out), 20, 0))
        if LAND in has:
            out.append(item(s, len(out), LAND, 20, 0))
        return out
    refused(try_mission(plan, params=[("MIS_TKO_LAND_REQ", req)]), text)
    flown(try_mission(lambda s: [item(s, 0, TAKEOFF, alt=10.0), wp(s, 1, 20, 0), item(s, 2, LAND, 20, 0)],
                      params=[("MIS_TKO_LAND_REQ", req)]))


def test_a_waypoint_outside_the_geofence_is_not_flown_and_a_new_fence_checks_again():
    def fence(s):
        return [item(s, 0, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 0, 0, 0.0, (50, 0, 0, 0),
                     mission_type=M.MAV_MISSION_TYPE_FENCE)]
    refused(try_mission(lambda s: [wp(s, 0, 20, 0), wp(s, 1, 80, 0)], fence=fence),
            "Geofence violation for waypoint 2")
    flown(try_mission(lambda s: [wp(s, 0, 20, 0), wp(s, 1, 40, 0)], fence=fence))
    sim, net, c = make("px4")
    upload(c, [wp(sim, 0, 20, 0), wp(sim, 1, 80, 0)])
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, *PX4_MISSION) == M.MAV_RESULT_ACCEPTED
    upload(c, fence(sim), mission_type=M.MAV_MISSION_TYPE_FENCE)
    assert "Geofence violation for waypoint 2" in texts(c)


def test_ardupilot_runs_no_feasibility_checks():
    sim, net, c = make("ardupilot", start_altitude_m=5)
    ack, _ = upload(c, [wp(sim, 0, 0, 0), wp(sim, 1, 2000, 0)])
    assert ack.type == M.MAV_MISSION_ACCEPTED
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, 1, 3) == M.MAV_RESULT_ACCEPTED  # AUTO
