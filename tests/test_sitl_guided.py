"""Altitude frames of COMMAND_INT and MISSION_ITEM positions, DO_SET_HOME, and ArduCopter's GUIDED
idioms (targets held or timed out as mode_guided.cpp does, MAVProxy's `velocity` mask, guided gotos by
MISSION_ITEM), in memory on simulated time."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec
from test_sitl_core import att_target, cmd, make, set_param

NAN = math.nan
CHANGE_MODE = M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
POS_ONLY = 0b110111111000  # 3576: MAVProxy `position`
VEL_ONLY = 0b110111000111  # 3527
MAVPROXY_VELOCITY = 4039  # MAVProxy `velocity`: velocity, accelerations ignored, FORCE_SET


def command_int(c, command, frame, p1=0.0, p2=0.0, p3=0.0, p4=NAN, lat=0.0, lon=0.0, alt=NAN):
    """Send a COMMAND_INT (lat/lon in degrees) and return its one ACK's result."""
    c.send(M.MAVLink_command_int_message(1, 1, frame, command, 0, 0, p1, p2, p3, p4,
                                         int(round(lat * 1e7)), int(round(lon * 1e7)), alt))
    acks = c.take("COMMAND_ACK")
    assert [a.command for a in acks] == [command]
    return acks[0].result


def texts(c):
    return [m.text for m in c.take("STATUSTEXT")]


def position(sim):
    w = sim.vehicles[0].row
    return float(w[rec.X]), float(w[rec.Y]), float(w[rec.Z])


def guided_hover(altitude=10.0):
    """ArduCopter personality hovering at altitude, in GUIDED."""
    sim, net, c = make("ardupilot", start_altitude_m=altitude)
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    return sim, net, c


def local_target(mask, frame=M.MAV_FRAME_LOCAL_NED, pos=(0, 0, 0), vel=(0, 0, 0)):
    return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, *pos, *vel, 0, 0, 0, 0, 0)


# --- altitude frames -----------------------------------------------------------------------------
ALTITUDE_15M = [(M.MAV_FRAME_GLOBAL, True), (M.MAV_FRAME_GLOBAL_INT, True),
                (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, False), (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, False),
                (M.MAV_FRAME_GLOBAL_TERRAIN_ALT, False), (M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, False)]


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
@pytest.mark.parametrize("frame,amsl", ALTITUDE_15M)
def test_do_reposition_reads_the_altitude_in_its_frame(personality, frame, amsl):
    """MAVProxy's `guided LAT LON 15` (frame 3, CHANGE_MODE) goes to 15 m above home, not 15 m AMSL."""
    sim, net, c = make(personality, start_altitude_m=5)
    home = sim.telemetry[0].home
    goal = home.offset(6.0, -4.0)
    alt = home.alt_m + 15.0 if amsl else 15.0
    assert command_int(c, M.MAV_CMD_DO_REPOSITION, frame, -1, CHANGE_MODE, 0, 0,
                       goal.lat_deg, goal.lon_deg, alt) == M.MAV_RESULT_ACCEPTED
    net.run(30.0)
    assert position(sim) == pytest.approx((6.0, -4.0, -15.0), abs=0.2)
    assert sim.vehicles[0].mode.name == ("AUTO_LOITER" if personality == "px4" else "GUIDED")


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
@pytest.mark.parametrize("command", [M.MAV_CMD_DO_REPOSITION, M.MAV_CMD_NAV_LAND, M.MAV_CMD_DO_SET_HOME])
def test_a_position_in_a_frame_that_is_not_global_is_refused_with_a_reason(personality, command):
    sim, net, c = make(personality, start_altitude_m=5)
    home = sim.telemetry[0].home
    before = (sim.vehicles[0].mode, home)
    assert command_int(c, command, M.MAV_FRAME_LOCAL_NED, 0, CHANGE_MODE, 0, 0,
                       home.lat_deg, home.lon_deg, 3.0) == M.MAV_RESULT_DENIED
    assert any("frame 1 refused" in t for t in texts(c))
    net.run(2.0)
    assert (sim.vehicles[0].mode, sim.telemetry[0].home) == before
    assert position(sim)[2] == pytest.approx(-5.0, abs=0.05)  # neither moved nor landing
    assert sim.counters.commands_rejected == 1


@pytest.mark.parametrize("frame", [M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_MISSION])
def test_nav_land_command_int_in_a_global_frame_lands_in_place(frame):
    sim, net, c = make("ardupilot", start_altitude_m=3)
    assert command_int(c, M.MAV_CMD_NAV_LAND, frame) == M.MAV_RESULT_ACCEPTED
    assert sim.vehicles[0].mode.name == "LAND"


def test_ardupilot_takes_off_by_command_int_only_in_relative_alt():
    """ArduCopter's handle_MAV_CMD_NAV_TAKEOFF denies a COMMAND_INT takeoff unless its frame is
    GLOBAL_RELATIVE_ALT; the altitude is then above home."""
    sim, net, c = guided_hover(altitude=0.0)
    assert cmd(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    amsl = sim.telemetry[0].home.alt_m + 6.0
    assert command_int(c, M.MAV_CMD_NAV_TAKEOFF, M.MAV_FRAME_GLOBAL, alt=amsl) == M.MAV_RESULT_DENIED
    assert any("NAV_TAKEOFF: frame 0 refused (use 3,6)" in t for t in texts(c))
    assert sim.vehicles[0].landed
    assert command_int(c, M.MAV_CMD_NAV_TAKEOFF, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, alt=6.0) == 0
    net.run(10.0)
    assert position(sim)[2] == pytest.approx(-6.0, abs=0.15)


def test_px4_reads_a_command_int_takeoff_amsl_whatever_the_frame():
    """PX4's mavlink_receiver drops COMMAND_INT's frame: param 7 of NAV_TAKEOFF is AMSL."""
    sim, net, c = make("px4")
    assert cmd(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    amsl = sim.telemetry[0].home.alt_m + 6.0
    assert command_int(c, M.MAV_CMD_NAV_TAKEOFF, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, alt=amsl) == 0
    net.run(10.0)
    assert position(sim)[2] == pytest.approx(-6.0, abs=0.15)


# --- DO_SET_HOME --------------------------------------------------------------------------------
@pytest.mark.parametrize("count", [1, 3])  # one vehicle's packers, and the fleet's batch
def test_do_set_home_here_moves_home_and_relative_altitude_not_the_local_origin(count):
    sim, net, c = make("ardupilot", start_altitude_m=5, count=count)
    origin = sim.telemetry[0].origin
    assert command_int(c, M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, -1, CHANGE_MODE,
                       lat=origin.offset(10.0, 0.0).lat_deg, lon=origin.lon_deg, alt=8.0) == 0
    net.run(25.0)
    c.take()
    assert cmd(c, M.MAV_CMD_DO_SET_HOME, 1) == M.MAV_RESULT_ACCEPTED
    (hp,) = [m for m in c.take("HOME_POSITION") if m.get_srcSystem() == 1]  # sent after the ACK
    x, y, z = position(sim)
    assert (hp.x, hp.y, hp.z) == pytest.approx((x, y, z), abs=1e-3)
    assert hp.altitude == pytest.approx((origin.alt_m - z) * 1e3, abs=1)
    assert hp.latitude == pytest.approx(origin.offset(x, y).lat_deg * 1e7, abs=1)
    net.run(0.2)
    lpn = [m for m in c.take("LOCAL_POSITION_NED") if m.get_srcSystem() == 1][-1]
    gpi = [m for m in c.take("GLOBAL_POSITION_INT") if m.get_srcSystem() == 1][-1]
    assert lpn.x == pytest.approx(10.0, abs=0.2)  # the local origin did not move
    assert abs(gpi.relative_alt) < 20 and gpi.alt == pytest.approx((origin.alt_m + 8.0) * 1e3, abs=200)


def test_do_set_home_at_a_point_is_where_rtl_returns_and_relative_altitudes_start():
    sim, net, c = make("ardupilot", start_altitude_m=5)
    origin = sim.telemetry[0].origin
    spot = origin.offset(-6.0, 8.0)
    assert command_int(c, M.MAV_CMD_DO_SET_HOME, M.MAV_FRAME_GLOBAL, 0, 0, 0, 0,
                       spot.lat_deg, spot.lon_deg, origin.alt_m + 2.0) == M.MAV_RESULT_ACCEPTED
    home = sim.telemetry[0].home
    assert (home.lat_deg, home.lon_deg, home.alt_m) == pytest.approx((spot.lat_deg, spot.lon_deg, origin.alt_m + 2.0))
    assert command_int(c, M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, -1, CHANGE_MODE,
                       lat=spot.lat_deg, lon=spot.lon_deg, alt=4.0) == 0
    net.run(25.0)
    assert position(sim) == pytest.approx((-6.0, 8.0, -6.0), abs=0.2)  # 4 m above a home 2 m up
    c.take()
    net.run(0.2)
    assert c.take("GLOBAL_POSITION_INT")[-1].relative_alt == pytest.approx(4000, abs=200)
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0  # GUIDED: fly off, then RTL
    c.send(local_target(POS_ONLY, pos=(5.0, 0.0, -6.0)))
    net.run(20.0)
    assert cmd(c, M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == 0
    net.run(40.0)
    v = sim.vehicles[0]
    assert v.landed and position(sim)[:2] == pytest.approx((-6.0, 8.0), abs=0.5)


def test_do_set_home_needs_the_whole_point():
    sim, net, c = make("px4")
    assert cmd(c, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 47.4, NAN, 500.0) == M.MAV_RESULT_DENIED
    assert any("DO_SET_HOME" in t for t in texts(c))
    assert sim.vehicles[0].home_ned == (0.0, 0.0, 0.0)


# --- DO_REPOSITION and GUIDED (ArduCopter) ------------------------------------------------------------
def test_ardupilot_do_reposition_enters_guided_only_when_its_flag_asks():
    sim, net, c = make("ardupilot", start_altitude_m=5)
    v = sim.vehicles[0]
    here = sim.telemetry[0].home
    assert command_int(c, M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, -1, 0,
                       lat=here.lat_deg, lon=here.lon_deg, alt=7.0) == M.MAV_RESULT_DENIED  # in LOITER
    assert v.mode.name == "LOITER" and any("CHANGE_MODE" in t for t in texts(c))
    assert command_int(c, M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, -1, CHANGE_MODE,
                       lat=here.lat_deg, lon=here.lon_deg, alt=7.0) == 0
    assert v.mode.name == "GUIDED"
    assert command_int(c, M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, -1, 0,
                       lat=here.lat_deg, lon=here.lon_deg, alt=9.0) == 0  # in GUIDED: no flag needed
    net.run(15.0)
    assert v.mode.name == "GUIDED" and position(sim)[2] == pytest.approx(-9.0, abs=0.15)


# --- GUIDED target lifetimes (ArduCopter) --------------------------------------------------------------
def test_ardupilot_one_shot_position_target_is_held_until_replaced():
    """MAVProxy `position 5 0 0`: BODY_NED, sent once; ArduCopter flies all of it."""
    sim, net, c = guided_hover()
    c.send(local_target(POS_ONLY, M.MAV_FRAME_BODY_NED, pos=(5.0, 0.0, 0.0)))
    net.run(20.0)
    assert not any("timed out" in t for t in texts(c))
    assert position(sim) == pytest.approx((5.0, 0.0, -10.0), abs=0.15)
    c.send(local_target(POS_ONLY, pos=(0.0, 3.0, -10.0)))  # replaced
    net.run(20.0)
    assert position(sim) == pytest.approx((0.0, 3.0, -10.0), abs=0.15)


def test_px4_one_shot_position_target_still_expires_after_com_of_loss_t():
    sim, net, c = make("px4", start_altitude_m=10)
    c.send(local_target(POS_ONLY, M.MAV_FRAME_BODY_NED, pos=(5.0, 0.0, 0.0)))
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, 129, 6, 0) == 0  # OFFBOARD
    net.run(1.2)
    assert sim.vehicles[0].mode.name == "AUTO_LOITER"


@pytest.mark.parametrize("timeout", [None, 1.5])  # GUID_TIMEOUT: the default 3 s, and set
def test_ardupilot_velocity_target_stops_after_guid_timeout_and_not_before(timeout):
    sim, net, c = guided_hover()
    if timeout is not None:
        set_param(c, "GUID_TIMEOUT", timeout)
    timeout = timeout or 3.0
    c.send(local_target(VEL_ONLY, vel=(2.0, 0.0, 0.0)))
    net.run(timeout - 0.05)
    w = sim.vehicles[0].row
    assert w[rec.VX] > 1.0 and w[rec.C_VX] == 2.0 and not any("timed out" in t for t in texts(c))
    net.run(0.1)
    assert any("timed out (%g s): stopping" % timeout in t for t in texts(c))
    net.run(10.0)
    stopped_at = position(sim)
    net.run(5.0)
    assert abs(w[rec.VX]) < 0.05 and position(sim) == pytest.approx(stopped_at, abs=0.05)
    assert sim.vehicles[0].mode.name == "GUIDED" and stopped_at[2] == pytest.approx(-10.0, abs=0.3)


def test_ardupilot_attitude_target_levels_and_holds_altitude_after_guid_timeout():
    sim, net, c = guided_hover()
    v = sim.vehicles[0]
    from quadsitl.core.attitude import quat_from_euler
    c.send(att_target(quat_from_euler(math.radians(8), 0, 0), 0.6))  # rolled, climbing 0.4 m/s
    net.run(2.9)
    assert v.row[rec.C_PHI] == pytest.approx(math.radians(8)) and v.row[rec.VZ] < -0.2
    net.run(0.2)
    assert any("level, hold altitude" in t for t in texts(c))
    net.run(8.0)
    z = position(sim)[2]
    net.run(5.0)
    assert abs(v.row[rec.PHI]) < math.radians(0.5) and position(sim)[2] == pytest.approx(z, abs=0.05)
    assert v.mode.name == "GUIDED"


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_mavproxy_velocity_mask_with_force_bit_is_a_velocity(personality):
    """MAVProxy `velocity 2 0 0`: type_mask 4039 (FORCE_SET, every acceleration ignored), BODY_NED."""
    sim, net, c = make(personality, start_altitude_m=10)
    sp = local_target(MAVPROXY_VELOCITY, M.MAV_FRAME_BODY_NED, vel=(2.0, 0.0, 0.0))
    c.send(sp)
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, *((129, 6, 0) if personality == "px4" else (1, 4))) == 0
    for _ in range(10):
        c.send(sp)
        net.run(0.25)
    v = sim.vehicles[0]
    assert v.setpoints_rejected == 0 and v.row[rec.VX] > 1.5
    c.send(local_target(MAVPROXY_VELOCITY & ~(64 | 128 | 256), M.MAV_FRAME_BODY_NED, vel=(2.0, 0.0, 0.0)))
    assert v.setpoints_rejected == 1  # a force with accelerations in it is still refused


# --- MISSION_ITEM gotos (ArduCopter) -----------------------------------------------------------------
def mission_item(c, current, lat, lon, alt, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT, legacy=False):
    if legacy:
        msg = M.MAVLink_mission_item_message(1, 1, 0, frame, M.MAV_CMD_NAV_WAYPOINT, current, 0, 0, 0, 0, 0,
                                             lat, lon, alt)
    else:
        msg = M.MAVLink_mission_item_int_message(1, 1, 0, frame, M.MAV_CMD_NAV_WAYPOINT, current, 0, 0, 0, 0, 0,
                                                 int(round(lat * 1e7)), int(round(lon * 1e7)), alt)
    c.send(msg)
    acks = c.take("MISSION_ACK")
    assert len(acks) == 1 and acks[0].mission_type == M.MAV_MISSION_TYPE_MISSION
    assert (acks[0].target_system, acks[0].target_component) == (255, 190)
    return acks[0].type


@pytest.mark.parametrize("legacy", [False, True], ids=["MISSION_ITEM_INT", "MISSION_ITEM"])
def test_guided_goto_by_mission_item_current_2(legacy):
    """MAVProxy `guided LAT LON ALT` with guided_use_reposition 0."""
    sim, net, c = guided_hover(5.0)
    goal = sim.telemetry[0].home.offset(-7.0, 5.0)
    assert mission_item(c, 2, goal.lat_deg, goal.lon_deg, 15.0, legacy=legacy) == M.MAV_MISSION_ACCEPTED
    net.run(30.0)
    assert position(sim) == pytest.approx((-7.0, 5.0, -15.0), abs=0.2)
    assert sim.vehicles[0].mode.name == "GUIDED"


def test_guided_goto_outside_guided_or_in_px4_is_refused_with_an_ack():
    sim, net, c = make("ardupilot", start_altitude_m=5)  # LOITER
    here = sim.telemetry[0].home
    assert mission_item(c, 2, here.lat_deg, here.lon_deg, 9.0) == M.MAV_MISSION_ERROR
    assert any("not flying in GUIDED" in t for t in texts(c))
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert mission_item(c, 2, here.lat_deg, here.lon_deg, 9.0, frame=M.MAV_FRAME_LOCAL_NED) == \
        M.MAV_MISSION_UNSUPPORTED_FRAME
    sim, net, c = make("px4", start_altitude_m=5)
    # PX4 has no goto idiom: an item outside an upload is MAV_MISSION_ERROR, "IGN MISSION_ITEM: No
    # transfer" (MavlinkMissionManager::handle_mission_item_both)
    assert mission_item(c, 2, here.lat_deg, here.lon_deg, 9.0) == M.MAV_MISSION_ERROR
    assert any("IGN MISSION_ITEM: No transfer" in t for t in texts(c))


def test_changealt_current_3_is_acknowledged_and_ignored_as_arducopter():
    """MAVProxy `changealt 12`: a legacy MISSION_ITEM, current = 3. ArduCopter 4.5 accepts it and
    does nothing with it (handle_change_alt_request is a to-do)."""
    sim, net, c = guided_hover(5.0)
    assert mission_item(c, 3, 0.0, 0.0, 12.0, legacy=True) == M.MAV_MISSION_ACCEPTED
    assert any("changealt" in t for t in texts(c))
    net.run(5.0)
    assert position(sim)[2] == pytest.approx(-5.0, abs=0.05)


def test_ardupilot_target_during_a_guided_takeoff_replaces_it():
    """MAVProxy `takeoff 10` then `guided …` before the climb ends: ArduCopter's set_destination
    switches GUIDED from its takeoff submode to the new target, which is flown, not dropped."""
    sim, net, c = guided_hover(altitude=0.0)
    assert cmd(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0 and cmd(c, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == 0
    net.run(3.0)
    goal = sim.telemetry[0].home.offset(4.0, 0.0)
    assert command_int(c, M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, -1, CHANGE_MODE,
                       lat=goal.lat_deg, lon=goal.lon_deg, alt=15.0) == 0
    net.run(25.0)
    assert position(sim) == pytest.approx((4.0, 0.0, -15.0), abs=0.2)
    assert sim.vehicles[0].mode.name == "GUIDED"


def test_px4_do_reposition_yaw_is_in_degrees():
    """PX4's navigator takes DO_REPOSITION p4 in degrees (math::radians(cmd.param4))."""
    sim, net, c = make("px4", start_altitude_m=5)
    home = sim.telemetry[0].home
    assert command_int(c, M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL, -1, CHANGE_MODE, 0, 90.0,
                       home.lat_deg, home.lon_deg, home.alt_m + 5.0) == 0
    net.run(15.0)
    assert sim.vehicles[0].row[rec.PSI] == pytest.approx(math.pi / 2, abs=0.02)
