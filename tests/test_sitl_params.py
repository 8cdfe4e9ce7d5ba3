"""The parameters users set from MAVSDK, QGC and MAVProxy, each changing what the vehicle does, in
each personality's names and units; parameters declared once. In memory, real MAVLink bytes,
simulated time."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec
from quadsitl.core.params import NAMES, PARAMS, ConfigError, apply_params, paper
from test_sitl_core import cmd, make, set_param

NAN = math.nan
INT32 = M.MAV_PARAM_TYPE_INT32
SIM_OWN = ("SIM_", "ATT_", "ZVEL_")


def texts(c):
    return [m.text for m in c.take("STATUSTEXT")]


def read(c, name):
    c.send(M.MAVLink_param_request_read_message(1, 1, name.encode(), -1))
    (pv,) = c.take("PARAM_VALUE")
    return pv


def track(net, seconds, sample, step=0.05):
    """Run for seconds of simulated time; the samples of sample() after every step."""
    out = []
    for _ in range(round(seconds / step)):
        net.run(step)
        out.append(sample())
    return out


def ground_speed(w):
    return math.hypot(w[rec.VX], w[rec.VY])


def hover(personality, altitude=10.0):
    """Hovering at altitude, in Hold (px4) or GUIDED (ardupilot), where a goto flies."""
    sim, net, c = make(personality, start_altitude_m=altitude)
    if personality == "ardupilot":
        assert cmd(c, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    return sim, net, c, sim.vehicles[0].row


def goto(c, sim, north, east, alt):
    """DO_REPOSITION (COMMAND_INT, above home) north, east metres from home at alt metres."""
    home = sim.telemetry[0].home
    p = home.offset(north, east)
    c.send(M.MAVLink_command_int_message(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_DO_REPOSITION, 0, 0,
                                         -1, M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, NAN,
                                         int(round(p.lat_deg * 1e7)), int(round(p.lon_deg * 1e7)), alt))
    (ack,) = c.take("COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_ACCEPTED


# --- the declaration ---------------------------------------------------------------------------
def test_each_personality_lists_its_own_names_and_the_simulators():
    px4, ardupilot = set(NAMES["px4"]), set(NAMES["ardupilot"])
    assert {"MIS_TAKEOFF_ALT", "MPC_XY_CRUISE", "MPC_Z_V_AUTO_UP", "MPC_Z_VEL_MAX_DN", "NAV_ACC_RAD",
            "RTL_RETURN_ALT", "COM_DISARM_LAND", "COM_OF_LOSS_T"} <= px4
    assert {"WPNAV_SPEED", "WPNAV_SPEED_UP", "WPNAV_SPEED_DN", "WPNAV_RADIUS", "RTL_ALT", "LAND_SPEED",
            "GUID_TIMEOUT", "DISARM_DELAY", "GUID_OPTIONS"} <= ardupilot
    assert all(name.startswith(SIM_OWN) for name in px4 & ardupilot)
    assert not ardupilot & {"MPC_XY_CRUISE", "COM_OF_LOSS_T", "COM_DISARM_LAND", "RTL_RETURN_ALT"}
    assert not px4 & {"WPNAV_SPEED", "GUID_TIMEOUT", "DISARM_DELAY", "RTL_ALT"}


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_param_list_is_the_personalitys_in_declaration_order(personality):
    sim, net, c = make(personality)
    c.send(M.MAVLink_param_request_list_message(1, 1))
    pvs = c.take("PARAM_VALUE")
    assert [p.param_id for p in pvs] == list(NAMES[personality])
    assert [p.param_index for p in pvs] == list(range(len(NAMES[personality])))


def test_ardupilot_names_read_and_write_in_arducopters_units():
    sim, net, c = make("ardupilot")
    v = sim.vehicles[0]
    assert read(c, "WPNAV_SPEED").param_value == 1000.0  # cm/s, ArduCopter's default
    assert read(c, "WPNAV_SPEED_UP").param_value == 250.0 and read(c, "WPNAV_SPEED_DN").param_value == 150.0
    assert read(c, "WPNAV_RADIUS").param_value == 200.0
    rtl_alt = read(c, "RTL_ALT")
    assert (rtl_alt.param_value, rtl_alt.param_type) == (1500.0, INT32)  # cm, INT32 cast as ArduPilot
    assert read(c, "LAND_SPEED").param_value == 50.0
    assert (read(c, "GUID_TIMEOUT").param_value, read(c, "DISARM_DELAY").param_value) == (3.0, 10.0)
    pv = set_param(c, "WPNAV_SPEED", 450.0)[-1]
    assert pv.param_value == 450.0 and v.config.outer.xy_cruise == 4.5
    set_param(c, "RTL_ALT", 2500.0, INT32)
    assert v.config.nav.return_alt_m == 25.0
    pv = set_param(c, "WPNAV_SPEED", 5.0)[-1]  # below ArduCopter's 10 cm/s
    assert pv.param_value == 450.0 and "cm/s" in sim.events[-1][2] and "WPNAV_SPEED" in sim.events[-1][2]


def test_px4_names_keep_px4s_defaults_and_ranges():
    sim, net, c = make("px4")
    expected = {"MIS_TAKEOFF_ALT": 2.5, "MPC_XY_CRUISE": 5.0, "MPC_Z_V_AUTO_UP": 3.0, "MPC_Z_V_AUTO_DN": 1.5,
                "MPC_Z_VEL_MAX_UP": 3.0, "MPC_Z_VEL_MAX_DN": 1.5, "NAV_ACC_RAD": 10.0, "RTL_RETURN_ALT": 60.0,
                "COM_DISARM_LAND": 2.0, "MPC_LAND_SPEED": 0.7, "COM_OF_LOSS_T": 1.0}
    assert {name: pytest.approx(read(c, name).param_value) for name in expected} == expected
    assert set_param(c, "MPC_XY_CRUISE", 2.0)[-1].param_value == 5.0  # PX4's minimum is 3 m/s
    assert sim.vehicles[0].config.outer.xy_cruise == 5.0


def test_toml_takes_the_simulators_and_either_personalitys_names():
    config = apply_params(paper(), {"WPNAV_SPEED": 300, "rtl_return_alt": 30.0, "ATT_THR_MODE": 0})
    assert (config.outer.xy_cruise, config.nav.return_alt_m) == (3.0, 30.0)
    for_ardupilot = config.for_personality("ardupilot")  # set by name: kept over ArduCopter's defaults
    assert (for_ardupilot.outer.xy_cruise, for_ardupilot.setpoints.thrust_mode) == (3.0, 0)
    assert for_ardupilot.nav.acceptance_radius_m == 2.0 and paper().for_personality("ardupilot").setpoints.thrust_mode == 1
    with pytest.raises(ConfigError, match=r"params.WPNAV_SPEED: 5.0 is out of range .* cm/s"):
        apply_params(paper(), {"WPNAV_SPEED": 5})
    with pytest.raises(ConfigError, match="did you mean WPNAV_SPEED"):
        apply_params(paper(), {"WPNAV_SPEDE": 500})


def test_every_per_personality_default_is_declared_once():
    differing = {s.name for s in PARAMS.values() if s.defaults}
    assert {"MPC_XY_CRUISE", "RTL_RETURN_ALT", "NAV_ACC_RAD", "COM_DISARM_LAND", "COM_OF_LOSS_T",
            "MPC_LAND_SPEED", "ATT_THR_MODE"} <= differing
    px4, ardupilot = paper().for_personality("px4"), paper().for_personality("ardupilot")
    for name in differing:
        assert px4.get_param(name) == PARAMS[name].default
        assert ardupilot.get_param(name) == PARAMS[name].defaults["ardupilot"]


# --- takeoff altitude ----------------------------------------------------------------------------
@pytest.mark.parametrize("mis_takeoff_alt,requested,expected", [(None, NAN, 2.5), (7.0, NAN, 7.0),
                                                                (7.0, 4.0, 7.0), (2.5, 6.0, 6.0)])
def test_px4_mis_takeoff_alt_is_the_default_and_the_least_takeoff_altitude(mis_takeoff_alt, requested, expected):
    """navigator takeoff.cpp: no altitude → MIS_TAKEOFF_ALT; a lower one is raised to it."""
    sim, net, c = make("px4")
    if mis_takeoff_alt is not None:
        set_param(c, "MIS_TAKEOFF_ALT", mis_takeoff_alt)
    assert cmd(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    amsl = sim.telemetry[0].home.alt_m + requested
    assert cmd(c, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, amsl) == 0
    assert f"Taking off to {expected:.1f} m" in texts(c)
    net.run(15.0)
    assert -sim.vehicles[0].row[rec.Z] == pytest.approx(expected, abs=0.05)


def test_ardupilot_refuses_a_takeoff_not_above_the_vehicle():
    """Mode::do_user_takeoff: "can't takeoff downwards"; ArduCopter has no default altitude."""
    sim, net, c = make("ardupilot")
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0 and cmd(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert cmd(c, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0) == M.MAV_RESULT_FAILED
    assert cmd(c, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, NAN) == M.MAV_RESULT_FAILED
    assert cmd(c, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0) == 0


# --- speeds --------------------------------------------------------------------------------------
@pytest.mark.parametrize("personality,name,value,speed", [
    ("px4", None, None, 5.0), ("px4", "MPC_XY_CRUISE", 3.0, 3.0),
    ("ardupilot", None, None, 10.0), ("ardupilot", "WPNAV_SPEED", 400.0, 4.0),
])
def test_gotos_fly_at_the_cruise_speed(personality, name, value, speed):
    """PX4's DO_REPOSITION at MPC_XY_CRUISE; ArduCopter's GUIDED position target at WPNAV_SPEED."""
    sim, net, c, w = hover(personality)
    if name:
        set_param(c, name, value)
    goto(c, sim, 150.0, 0.0, 10.0)
    speeds = track(net, 60.0, lambda: ground_speed(w))
    assert max(speeds) == pytest.approx(speed, rel=0.06)
    assert float(w[rec.X]) == pytest.approx(150.0, abs=0.3)  # arrived and stopped


@pytest.mark.parametrize("personality,up,dn,values,climb,descent", [
    ("px4", None, None, None, 3.0, 1.5),
    ("px4", "MPC_Z_V_AUTO_UP", "MPC_Z_V_AUTO_DN", (1.5, 1.0), 1.5, 1.0),
    ("ardupilot", None, None, None, 2.5, 1.5),
    ("ardupilot", "WPNAV_SPEED_UP", "WPNAV_SPEED_DN", (150.0, 80.0), 1.5, 0.8),
])
def test_gotos_climb_and_descend_at_the_auto_speeds(personality, up, dn, values, climb, descent):
    sim, net, c, w = hover(personality)
    if up:
        set_param(c, up, values[0])
        set_param(c, dn, values[1])
    goto(c, sim, 0.0, 0.0, 40.0)
    assert max(track(net, 25.0, lambda: -w[rec.VZ])) == pytest.approx(climb, rel=0.05)
    goto(c, sim, 0.0, 0.0, 15.0)
    assert max(track(net, 35.0, lambda: w[rec.VZ])) == pytest.approx(descent, rel=0.05)
    assert -w[rec.Z] == pytest.approx(15.0, abs=0.1)


def test_ardupilot_takeoff_climbs_at_wpnav_speed_up():
    sim, net, c = make("ardupilot")
    set_param(c, "WPNAV_SPEED_UP", 120.0)
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0 and cmd(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert cmd(c, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10.0) == 0
    w = sim.vehicles[0].row
    assert max(track(net, 10.0, lambda: -w[rec.VZ])) == pytest.approx(1.2, rel=0.05)


@pytest.mark.parametrize("name,value,vz,limit", [(None, None, -6.0, -3.0), ("MPC_Z_VEL_MAX_UP", 1.0, -6.0, -1.0),
                                                 (None, None, 4.0, 1.5), ("MPC_Z_VEL_MAX_DN", 0.8, 4.0, 0.8)])
def test_px4_offboard_velocity_is_limited_by_mpc_z_vel_max(name, value, vz, limit):
    sim, net, c = make("px4", start_altitude_m=40)
    if name:
        set_param(c, name, value)
    sp = M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0b110111000111, 0, 0, 0, 0, 0, vz,
                                                         0, 0, 0, 0, 0)
    c.send(sp)
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, 129, 6, 0) == 0
    w = sim.vehicles[0].row
    seen = []
    for _ in range(40):
        c.send(sp)
        seen += track(net, 0.1, lambda: float(w[rec.VZ]), step=0.05)
    extreme = min(seen) if vz < 0 else max(seen)
    assert extreme == pytest.approx(limit, rel=0.03)


# --- RTL -----------------------------------------------------------------------------------------
def rtl_from(personality, north, altitude, **params):
    """Hovering north of home at altitude, RTL; (highest altitude, distance from home when the
    descent began, altitude then, speeds) once it has landed."""
    sim, net, c, w = hover(personality, altitude)
    for name, value in params.items():
        set_param(c, name, value)
    goto(c, sim, north, 0.0, altitude)
    net.run(40.0)
    c.take()
    assert cmd(c, M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == 0
    highest, began = 0.0, None
    for _ in range(2400):
        net.run(0.1)
        highest = max(highest, -float(w[rec.Z]))
        if began is None and "RTL: landing at home" in texts(c):
            began = (math.hypot(w[rec.X], w[rec.Y]), -float(w[rec.Z]))
        if not sim.vehicles[0].armed:
            break
    assert sim.vehicles[0].landed and math.hypot(w[rec.X], w[rec.Y]) < 0.5
    return highest, began


@pytest.mark.parametrize("personality,params,climbs_to", [
    ("px4", {}, 60.0), ("px4", {"RTL_RETURN_ALT": 20.0}, 20.0),
    ("ardupilot", {}, 15.0), ("ardupilot", {"RTL_ALT": 2500.0}, 25.0),
])
def test_rtl_climbs_to_the_return_altitude_first(personality, params, climbs_to):
    highest, (distance, altitude) = rtl_from(personality, 30.0, 5.0, **params)
    assert highest == pytest.approx(climbs_to, abs=0.5)
    assert altitude == pytest.approx(climbs_to, abs=0.5)  # the return flies at it


def test_rtl_above_the_return_altitude_returns_where_it_is():
    highest, (distance, altitude) = rtl_from("px4", 30.0, 25.0, RTL_RETURN_ALT=10.0)
    assert highest == pytest.approx(25.0, abs=0.3) and altitude == pytest.approx(25.0, abs=0.3)


@pytest.mark.parametrize("personality,params,radius", [
    ("px4", {"RTL_RETURN_ALT": 10.0}, 10.0), ("px4", {"RTL_RETURN_ALT": 10.0, "NAV_ACC_RAD": 1.0}, 1.0),
    ("ardupilot", {}, 2.0), ("ardupilot", {"WPNAV_RADIUS": 800.0}, 8.0),
])
def test_rtl_descends_within_the_acceptance_radius(personality, params, radius):
    highest, (distance, altitude) = rtl_from(personality, 40.0, 10.0, **params)
    assert radius - 0.8 < distance < radius


# --- landing -------------------------------------------------------------------------------------
@pytest.mark.parametrize("personality,name,value,speed", [
    ("px4", None, None, 0.7), ("px4", "MPC_LAND_SPEED", 1.0, 1.0),
    ("ardupilot", None, None, 0.5), ("ardupilot", "LAND_SPEED", 100.0, 1.0),
])
def test_landing_ends_at_the_land_speed(personality, name, value, speed):
    sim, net, c = make(personality, start_altitude_m=4)
    if name:
        set_param(c, name, value)
    assert cmd(c, M.MAV_CMD_NAV_LAND, 0, 0, 0, NAN) == 0
    w = sim.vehicles[0].row
    net.run(2.0)
    assert float(w[rec.VZ]) == pytest.approx(speed, rel=0.03)


@pytest.mark.parametrize("personality,speed", [("px4", 1.5), ("ardupilot", 1.5)])
def test_landing_from_high_up_descends_at_the_auto_speed_first(personality, speed):
    """PX4 above MPC_LAND_ALT1 (10 m), ArduCopter above LAND_ALT_LOW (10 m): MPC_Z_V_AUTO_DN / WPNAV_SPEED_DN."""
    sim, net, c = make(personality, start_altitude_m=30)
    assert cmd(c, M.MAV_CMD_NAV_LAND, 0, 0, 0, NAN) == 0
    w = sim.vehicles[0].row
    net.run(6.0)
    assert float(w[rec.VZ]) == pytest.approx(speed, rel=0.03)


def test_ardupilot_disarm_delay_is_the_wait_after_landing():
    sim, net, c = make("ardupilot")
    set_param(c, "DISARM_DELAY", 3.0, INT32)
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0 and cmd(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    net.run(2.9)
    assert sim.vehicles[0].armed
    net.run(0.2)
    assert not sim.vehicles[0].armed
