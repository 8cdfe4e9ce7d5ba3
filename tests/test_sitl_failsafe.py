"""The manual-input and GCS-link failsafes in memory, on simulated time: each fires at its timeout
and not before, and does what its parameter says (quadsitl/autopilot/failsafe.py)."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from test_sitl_core import cmd, make, set_param
from test_sitl_manual import airborne, enter, fly, joystick, rc, texts

EPS = 0.05  # how close to a timeout the checks look, either side


def mode(sim):
    return sim.vehicles[0].mode.name


def wait_until(net, t):
    net.run(t - net.sim.t)


def fires_at(net, t, before, after):
    """The mode is still `before` just ahead of simulated time t and `after` just past it."""
    wait_until(net, t - EPS)
    assert mode(net.sim) == before, f"changed before t = {t:g} s"
    wait_until(net, t + EPS)
    assert mode(net.sim) == after, f"not changed by t = {t:g} s"


# --- manual input: PX4 ---------------------------------------------------------------------------
def test_px4_manual_loss_fires_at_com_rc_loss_t_holds_com_fail_act_t_then_returns():
    sim, net, c = airborne(mode="POSCTL")
    fly(c, joystick(), 1.0)
    last = sim.t - 0.05  # the last stick message
    c.take()
    fires_at(net, last + 0.5, "POSCTL", "AUTO_LOITER")
    assert "Failsafe: manual control lost, Hold, then Return in 5 s" in texts(c)
    fires_at(net, last + 0.5 + 5.0 + EPS, "AUTO_LOITER", "AUTO_RTL")
    assert "Failsafe: manual control lost: Return" in texts(c)
    fly(c, joystick(), 0.2)
    assert "Manual control regained" in texts(c)
    assert mode(sim) == "AUTO_RTL"  # regaining the sticks does not undo the failsafe


@pytest.mark.parametrize("action, expected", [(1, "AUTO_LOITER"), (3, "AUTO_LAND")])
def test_px4_nav_rcl_act_chooses_the_action(action, expected):
    sim, net, c = airborne(mode="ALTCTL")
    set_param(c, "NAV_RCL_ACT", action)
    set_param(c, "COM_FAIL_ACT_T", 0.0)
    set_param(c, "COM_RC_LOSS_T", 2.0)
    fly(c, joystick(), 0.5)
    fires_at(net, sim.t - 0.05 + 2.0, "ALTCTL", expected)


def test_px4_without_sticks_at_arming_no_manual_failsafe_until_they_come():
    sim, net, c = airborne()  # armed and hovering in Hold, no sticks ever
    net.run(10.0)
    assert mode(sim) == "AUTO_LOITER" and not sim.vehicles[0].failsafe.manual_lost
    fly(c, joystick(), 0.5)  # sticks arrive while in Hold: now their loss is a failsafe
    set_param(c, "COM_FAIL_ACT_T", 0.0)
    net.run(1.0)
    assert mode(sim) == "AUTO_RTL"


def test_px4_com_rcl_except_hold_keeps_holding():
    sim, net, c = airborne()
    set_param(c, "COM_RCL_EXCEPT", 2)  # bit 1: Hold and the other auto modes
    fly(c, joystick(), 0.5)
    net.run(10.0)
    assert mode(sim) == "AUTO_LOITER" and not sim.vehicles[0].failsafe.manual_lost


def test_manual_loss_on_the_ground_disarms():
    sim, net, c = make()
    enter(c, "px4", "POSCTL")
    assert cmd(c, 400, 1) == 0
    fly(c, joystick(), 1.0)
    net.run(1.0)
    assert not sim.vehicles[0].armed
    assert "Failsafe: disarmed (manual control lost)" in texts(c)


# --- manual input: ArduCopter ----------------------------------------------------------------------
def test_ardupilot_radio_failsafe_fires_rc_fs_timeout_after_the_overrides_expire_then_rtl():
    sim, net, c = airborne("ardupilot", "ALT_HOLD")
    fly(c, rc(ch3=1500), 1.0)
    last = sim.t - 0.05
    c.take()
    fires_at(net, last + 3.0 + 1.0, "ALT_HOLD", "RTL")  # RC_OVERRIDE_TIME 3 s, then RC_FS_TIMEOUT 1 s
    assert "Radio Failsafe: Return" in texts(c)


@pytest.mark.parametrize("enable, expected", [(3, "LAND"), (4, "SMART_RTL"), (7, "BRAKE"), (0, "ALT_HOLD")])
def test_ardupilot_fs_thr_enable_chooses_the_action(enable, expected):
    sim, net, c = airborne("ardupilot", "ALT_HOLD")
    set_param(c, "FS_THR_ENABLE", enable)
    set_param(c, "RC_FS_TIMEOUT", 0.5)
    set_param(c, "RC_OVERRIDE_TIME", 1.0)
    fly(c, rc(ch3=1500), 0.5)
    fires_at(net, sim.t - 0.05 + 1.5, "ALT_HOLD", expected)
    if enable == 0:
        assert "Radio Failsafe: no action (disabled)" in texts(c)


def test_ardupilot_a_landing_vehicle_goes_on_landing():
    sim, net, c = airborne("ardupilot", "ALT_HOLD")
    fly(c, rc(ch3=1500), 0.5)
    assert cmd(c, 176, 1, 9) == 0  # LAND
    net.run(5.0)
    assert mode(sim) == "LAND"
    assert "Radio Failsafe: continue landing" in texts(c)


# --- the GCS link ------------------------------------------------------------------------------------
def gcs_heartbeat(c, mav_type=M.MAV_TYPE_GCS):
    c.send(M.MAVLink_heartbeat_message(mav_type, 8, 0, 0, 0, 3))


def test_px4_gcs_loss_fires_at_com_dl_loss_t_with_nav_dll_act():
    sim, net, c = airborne()
    set_param(c, "NAV_DLL_ACT", 3)  # Land
    set_param(c, "COM_FAIL_ACT_T", 0.0)
    for _ in range(5):
        gcs_heartbeat(c)
        net.run(1.0)
    last = sim.t - 1.0
    c.take()
    fires_at(net, last + 10.0, "AUTO_LOITER", "AUTO_LAND")
    assert "Failsafe: connection to ground station lost: Land" in texts(c)
    gcs_heartbeat(c)
    net.run(0.1)
    assert "Connection to ground station regained" in texts(c)


def test_px4_only_a_gcs_heartbeat_keeps_the_link_and_nav_dll_act_0_does_nothing():
    sim, net, c = airborne()
    set_param(c, "COM_FAIL_ACT_T", 0.0)
    net.run(15.0)  # NAV_DLL_ACT 0 (the default): no failsafe
    assert mode(sim) == "AUTO_LOITER" and not texts(c)
    set_param(c, "NAV_DLL_ACT", 2)
    gcs_heartbeat(c)
    for _ in range(12):
        gcs_heartbeat(c, M.MAV_TYPE_ONBOARD_CONTROLLER)  # a companion computer is not a GCS
        net.run(1.0)
    assert mode(sim) == "AUTO_RTL"


def test_ardupilot_gcs_failsafe_counts_messages_from_sysid_mygcs_only():
    sim, net, c = airborne("ardupilot")
    set_param(c, "FS_GCS_ENABLE", 1)
    other = net.peer(1, port=50001, sysid=245)  # MAVSDK's system id
    for _ in range(4):
        other.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        net.run(1.0)
    last = sim.t - 4.0  # the PARAM_SET from 255 is the last message SYSID_MYGCS sent
    fires_at(net, last + 5.0, "LOITER", "RTL")
    assert "GCS Failsafe: Return" in texts(c)


def test_ardupilot_rc_fs_timeout_takes_arducopters_range_up_to_10_s():
    sim, net, c = make("ardupilot")
    assert set_param(c, "RC_FS_TIMEOUT", 10.0)[0].param_value == 10.0
    assert set_param(c, "RC_FS_TIMEOUT", 10.5)[0].param_value == 10.0  # refused: kept
