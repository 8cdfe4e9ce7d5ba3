"""Manual flight in memory: MANUAL_CONTROL and RC_CHANNELS_OVERRIDE fly the manual modes of both
personalities as their autopilots map the sticks (quadsitl/autopilot/manual_control.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec
from test_sitl_core import cmd, make, set_param

PX4_MODES = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "ACRO": 5, "STABILIZED": 7}
ARDU_MODES = {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "LOITER": 5}
PERIOD = 0.05  # 20 Hz of stick messages, as QGroundControl's joystick sends them


def joystick(x=0, y=0, z=500, r=0):
    return M.MAVLink_manual_control_message(1, x, y, z, r, 0)


def rc(**channels):
    """RC_CHANNELS_OVERRIDE of channels 1..8 given as ch1=..., the others left alone (65535)."""
    values = [channels.get(f"ch{k}", 65535) for k in range(1, 9)]
    return M.MAVLink_rc_channels_override_message(1, 1, *values)


def airborne(personality="px4", mode=None, altitude=10.0, **kw):
    sim, net, c = make(personality, start_altitude_m=altitude, **kw)
    if mode is not None:
        enter(c, personality, mode)
    return sim, net, c


def enter(c, personality, mode):
    if personality == "px4":
        assert cmd(c, 176, 1, PX4_MODES[mode], 0) == 0
    else:
        assert cmd(c, 176, 1, ARDU_MODES[mode]) == 0


def fly(c, msg, seconds, sample=None):
    """Send msg at 20 Hz for a while; sample(row) after each message, if given."""
    w = c.net.sim.fleet.ws[0]
    out = []
    for _ in range(round(seconds / PERIOD)):
        c.send(msg)
        c.net.run(PERIOD)
        if sample is not None:
            out.append(sample(w))
    return out


def rate_deg_s(values, seconds):
    """The mean rate of change of an angle sampled at 20 Hz over `seconds` (unwrapped)."""
    u = np.unwrap(values)
    return math.degrees(u[-1] - u[0]) / (seconds - PERIOD)


def texts(c):
    """The STATUSTEXTs received, chunks of one text joined."""
    out, last_id = [], None
    for m in c.take("STATUSTEXT"):
        if m.id and m.id == last_id:
            out[-1] += m.text
        else:
            out.append(m.text)
        last_id = m.id
    return out


# --- PX4 Position: climb, yaw and speed at the stick's mapped rates ----------------------------
def test_px4_position_full_throttle_and_yaw_climb_at_mpc_z_vel_max_up_and_turn_at_mpc_man_y_max():
    sim, net, c = airborne(mode="POSCTL")
    fly(c, joystick(z=1000, r=1000), 3.0)  # settle on the rates
    samples = fly(c, joystick(z=1000, r=1000), 2.0, lambda w: (w[rec.PSI], w[rec.VZ]))
    assert rate_deg_s([s[0] for s in samples], 2.0) == pytest.approx(150.0, abs=2.0)  # MPC_MAN_Y_MAX
    assert np.mean([s[1] for s in samples]) == pytest.approx(-3.0, abs=0.05)  # MPC_Z_VEL_MAX_UP, up
    fly(c, joystick(z=0), 4.0)
    assert sim.fleet.ws[0][rec.VZ] == pytest.approx(1.5, abs=0.05)  # MPC_Z_VEL_MAX_DN, down


def test_px4_position_stick_speed_follows_its_parameters_and_the_heading():
    sim, net, c = airborne(mode="POSCTL")
    # The direct mapping: MPC_POS_MODE 4 splits MPC_JERK_MAX between the axes by the change of the
    # acceleration, so a stick given while still turning leaves a little of it on the other axis.
    set_param(c, "MPC_POS_MODE", 0)
    set_param(c, "MPC_VEL_MANUAL", 6.0)
    fly(c, joystick(r=1000), 0.6)  # turn to 90 deg: forward is then east
    fly(c, joystick(x=1000), 12.0)
    w = sim.fleet.ws[0]
    assert math.hypot(w[rec.VX], w[rec.VY]) == pytest.approx(6.0, abs=0.1)
    assert math.remainder(w[rec.PSI], 2 * math.pi) == pytest.approx(math.pi / 2, abs=0.01)
    assert math.atan2(w[rec.VY], w[rec.VX]) == pytest.approx(math.pi / 2, abs=0.02)


def test_px4_position_half_stick_is_shaped_by_deadzone_and_expo():
    sim, net, c = airborne(mode="POSCTL")
    fly(c, joystick(x=500), 12.0)
    # MPC_HOLD_DZ 0.1, MPC_XY_MAN_EXPO 0.6: (0.5 - 0.1) / 0.9 = 0.444 -> 0.4 * 0.444 + 0.6 * 0.444^3
    v = 0.4 * (0.4 / 0.9) + 0.6 * (0.4 / 0.9) ** 3
    assert sim.fleet.ws[0][rec.VX] == pytest.approx(10.0 * v, abs=0.05)
    fly(c, joystick(x=80), 1.0)  # inside the deadzone: brake
    fly(c, joystick(x=80), 8.0)
    assert abs(sim.fleet.ws[0][rec.VX]) < 0.05


def test_px4_centred_sticks_brake_then_hold_where_the_vehicle_stopped():
    sim, net, c = airborne(mode="POSCTL")
    fly(c, joystick(x=1000, z=800), 4.0)
    fly(c, joystick(), 15.0)
    w = sim.fleet.ws[0]
    here = (w[rec.X], w[rec.Y], w[rec.Z])
    fly(c, joystick(), 5.0)
    assert math.dist(here, (w[rec.X], w[rec.Y], w[rec.Z])) < 0.05


# --- PX4 Position with MPC_POS_MODE 4: the stick sets an acceleration -----------------------------
def _full_stick_speeds(pos_mode, seconds=8.0):
    """The forward speed at 20 Hz under full forward stick, from a hover in Position."""
    sim, net, c = airborne(mode="POSCTL")
    set_param(c, "MPC_POS_MODE", pos_mode)
    return sim, c, fly(c, joystick(x=1000), seconds, lambda w: float(w[rec.VX]))


def _peak_acceleration(speeds, window=4):
    """The largest mean acceleration over `window` samples (0.2 s), m/s²."""
    return max((b - a) / (window * PERIOD) for a, b in zip(speeds, speeds[window:]))


def test_px4_acceleration_based_full_stick_accelerates_at_mpc_acc_hor_and_settles_at_mpc_vel_manual():
    sim, c, speeds = _full_stick_speeds(4)
    # MPC_ACC_HOR 3 m/s²: the stick's 2·MPC_ACC_HOR less the drag, jerk-limited (MPC_JERK_MAX),
    # tilt-limited and followed by the velocity loop, peaks below MPC_ACC_HOR.
    assert 0.7 * 3.0 < _peak_acceleration(speeds) < 1.1 * 3.0
    assert 0.95 * 10.0 < speeds[-1] < 10.05  # the drag settles it at MPC_VEL_MANUAL


def test_px4_direct_velocity_steps_the_speed_faster_than_mpc_acc_hor():
    """The checker above must fail for MPC_POS_MODE 0: the step is limited by the tilt alone."""
    sim, c, speeds = _full_stick_speeds(0, seconds=2.0)
    assert _peak_acceleration(speeds) > 1.1 * 3.0


def test_px4_acceleration_based_centred_sticks_brake_to_a_stop_and_hold_there():
    sim, c, speeds = _full_stick_speeds(4, seconds=4.0)
    fly(c, joystick(), 12.0)
    w = sim.fleet.ws[0]
    assert math.hypot(w[rec.VX], w[rec.VY]) < 0.1
    here = (w[rec.X], w[rec.Y])
    fly(c, joystick(), 3.0)
    assert math.dist(here, (w[rec.X], w[rec.Y])) < 0.1


# --- tilt modes --------------------------------------------------------------------------------
@pytest.mark.parametrize("personality, mode, tilt", [("px4", "ALTCTL", 35.0), ("px4", "STABILIZED", 35.0),
                                                     ("ardupilot", "ALT_HOLD", 20.0),
                                                     ("ardupilot", "STABILIZE", 20.0)])
def test_full_pitch_stick_tilts_to_the_manual_tilt_limit(personality, mode, tilt):
    """MPC_MAN_TILT_MAX (35 deg) in PX4; ANGLE_MAX in ArduCopter (quadsitl's 20 deg default)."""
    sim, net, c = airborne(personality, mode)
    fly(c, joystick(x=1000), 3.0)
    w = sim.fleet.ws[0]
    assert math.degrees(w[rec.C_THETA]) == pytest.approx(-tilt, abs=1e-6)  # forward: nose down
    assert math.degrees(w[rec.THETA]) == pytest.approx(-tilt, abs=1.0)
    fly(c, joystick(x=1000, y=1000), 0.1)  # a diagonal stick tilts no further than a straight one
    assert math.degrees(math.hypot(w[rec.C_PHI], w[rec.C_THETA])) == pytest.approx(tilt, abs=1e-6)


def test_altitude_mode_holds_the_altitude_while_tilted():
    sim, net, c = airborne(mode="ALTCTL")
    z = sim.fleet.ws[0][rec.Z]
    fly(c, joystick(y=600), 4.0)
    assert abs(sim.fleet.ws[0][rec.Z] - z) < 0.3
    assert sim.fleet.ws[0][rec.VY] > 2.0  # rolled right: it goes east


def test_stabilized_throttle_is_collective_thrust_through_the_hover_thrust():
    sim, net, c = airborne(mode="STABILIZED")
    fly(c, joystick(z=500), 2.0)
    w = sim.fleet.ws[0]
    assert abs(w[rec.VZ]) < 0.05  # mid-stick: the hover thrust
    fly(c, joystick(z=1000), 1.0)
    assert w[rec.C_THRUST] == pytest.approx(sim.vehicles[0].config.plant.thrust_max_n)
    assert w[rec.VZ] < -3.0  # climbing hard
    fly(c, joystick(z=0), 0.5)  # MPC_MANTHR_MIN at zero throttle
    assert w[rec.C_THRUST] == pytest.approx(0.08 * sim.vehicles[0].config.plant.thrust_max_n)


# --- Acro ----------------------------------------------------------------------------------------
def test_px4_acro_flies_the_rate_of_mc_acro_r_max():
    sim, net, c = airborne(mode="ACRO")
    for name, value in (("MC_ACRO_EXPO", 0.0), ("MC_ACRO_SUPEXPO", 0.0), ("MC_ACRO_R_MAX", 90.0)):
        set_param(c, name, value)
    fly(c, joystick(), 0.5)
    samples = fly(c, joystick(y=1000), 1.0, lambda w: (w[rec.C_PHI], w[rec.PHI]))
    assert rate_deg_s([s[0] for s in samples], 1.0) == pytest.approx(90.0, abs=0.5)
    assert math.degrees(samples[-1][1]) == pytest.approx(90.0 * 0.95, abs=15.0)  # the body follows
    fly(c, joystick(), 1.0)  # centred: the rotation stops where it is
    phi = sim.fleet.ws[0][rec.C_PHI]
    fly(c, joystick(), 1.0)
    assert sim.fleet.ws[0][rec.C_PHI] == pytest.approx(phi, abs=1e-9)


def test_acro_on_the_euler_body_holds_pitch_at_its_envelope_and_says_so():
    sim, net, c = airborne(mode="ACRO", altitude=60.0)
    c.take()
    fly(c, joystick(x=-1000), 2.0)  # full back stick: nose up at MC_ACRO_P_MAX
    w = sim.fleet.ws[0]
    said = texts(c)
    assert said.count("Acro: pitch held at 79 deg, the envelope of the Euler attitude reference") == 1, said
    assert math.degrees(w[rec.C_THETA]) == pytest.approx(79.0, abs=1e-6)
    assert sim.fleet.status(0) == rec.STATUS_OK  # never reached the singularity guard (89 deg)


def test_acro_on_the_quaternion_body_rolls_through_inverted_and_on():
    """SIM_BODY 1: the roll reference is kept within half a turn of the roll angle, so a roll goes
    on through ±180 deg (the quaternion body reports roll in (-180, 180])."""
    sim, net, c = airborne(mode="ACRO", altitude=200.0)
    set_param(c, "SIM_BODY", 1)
    for name, value in (("MC_ACRO_EXPO", 0.0), ("MC_ACRO_SUPEXPO", 0.0), ("MC_ACRO_R_MAX", 180.0)):
        set_param(c, name, value)
    samples = fly(c, joystick(y=1000, z=1000), 2.5, lambda w: w[rec.PHI])
    turned = math.degrees(np.unwrap(samples)[-1] - samples[0])
    assert turned > 330.0, turned  # most of a whole roll, through inverted
    assert sim.fleet.status(0) == rec.STATUS_OK


def _flip(body, sticks, rate_deg_s=180.0):
    """A full turn of `sticks` in PX4 Acro at rate_deg_s (expo off, so exactly 360 deg of reference in
    360 / rate_deg_s s), then centred sticks for 3 s; returns the vehicle's body-z "up" component
    (cos roll cos pitch, -1 inverted) at every sample, and the run."""
    sim, net, c = airborne(mode="ACRO", altitude=100.0)
    set_param(c, "SIM_BODY", body)
    for name, value in (("MC_ACRO_EXPO", 0.0), ("MC_ACRO_SUPEXPO", 0.0), ("MC_ACRO_R_MAX", rate_deg_s),
                        ("MC_ACRO_P_MAX", rate_deg_s)):
        set_param(c, name, value)
    c.take()
    up = lambda w: math.cos(w[rec.PHI]) * math.cos(w[rec.THETA])
    tilt = fly(c, sticks, 360.0 / rate_deg_s, up) + fly(c, joystick(), 3.0, up)
    return tilt, sim, c


@pytest.mark.parametrize("sticks", [joystick(x=-1000), joystick(y=1000)], ids=["pitch", "roll"])
def test_acro_on_the_quaternion_body_flies_a_full_flip_and_ends_level(sticks):
    tilt, sim, c = _flip(1, sticks)
    assert min(tilt) < -0.95, min(tilt)  # passed inverted
    w = sim.fleet.ws[0]
    assert sim.fleet.status(0) == rec.STATUS_OK
    assert max(abs(math.degrees(w[rec.PHI])), abs(math.degrees(w[rec.THETA]))) < 2.0  # level again
    assert abs(math.degrees(w[rec.Q])) < 2.0 and abs(math.degrees(w[rec.P])) < 2.0
    assert not [t for t in texts(c) if "envelope" in t]


def test_acro_pitch_flip_on_the_euler_body_stops_at_its_envelope():
    tilt, sim, c = _flip(0, joystick(x=-1000))
    assert min(tilt) > 0.0, min(tilt)  # never past 90 deg of pitch, so never inverted
    assert sim.fleet.status(0) == rec.STATUS_OK
    assert any("envelope of the Euler attitude reference" in t for t in texts(c))


def test_ardupilot_acro_rates_and_trainer():
    sim, net, c = airborne("ardupilot", "ACRO")
    set_param(c, "ACRO_TRAINER", 0)
    set_param(c, "ACRO_RP_EXPO", 0.0)
    samples = fly(c, joystick(y=500), 0.5, lambda w: w[rec.C_PHI])
    # RC1_DZ 20 of 500: (0.5 - 0.04) / 0.96 of ACRO_RP_RATE 360 deg/s
    assert rate_deg_s(samples, 0.5) == pytest.approx(360.0 * 0.46 / 0.96, abs=1.0)
    set_param(c, "ACRO_TRAINER", 2)  # the default: self-levelling, lean limited to ANGLE_MAX
    fly(c, joystick(y=1000), 2.0)
    assert math.degrees(sim.fleet.ws[0][rec.C_PHI]) == pytest.approx(20.0, abs=1e-6)
    fly(c, joystick(), 6.0)
    assert abs(math.degrees(sim.fleet.ws[0][rec.PHI])) < 2.0  # levelled by itself


# --- ArduCopter through RC overrides (MAVProxy's `rc`) ---------------------------------------------
def test_ardupilot_alt_hold_throttle_override_climbs_at_pilot_speed_up_beyond_thr_dz():
    sim, net, c = airborne("ardupilot", "ALT_HOLD")
    fly(c, rc(ch3=1900), 4.0)
    # throttle 0.9: (0.9 - 0.5 - 0.1) / (0.5 - 0.1) of PILOT_SPEED_UP 2.5 m/s (THR_DZ 100)
    assert sim.fleet.ws[0][rec.VZ] == pytest.approx(-2.5 * 0.75, abs=0.05)
    fly(c, rc(ch3=1580), 4.0)  # inside THR_DZ: hold
    z = sim.fleet.ws[0][rec.Z]
    fly(c, rc(ch3=1580), 3.0)
    assert abs(sim.fleet.ws[0][rec.Z] - z) < 0.05
    set_param(c, "PILOT_SPEED_DN", 100.0)  # cm/s
    fly(c, rc(ch3=1000), 4.0)
    assert sim.fleet.ws[0][rec.VZ] == pytest.approx(1.0, abs=0.05)


def test_ardupilot_loiter_yaw_override_turns_at_pilot_y_rate():
    sim, net, c = airborne("ardupilot", "LOITER")
    fly(c, rc(ch3=1500, ch4=2000), 2.0)
    samples = fly(c, rc(ch3=1500, ch4=2000), 1.0, lambda w: w[rec.PSI])
    assert rate_deg_s(samples, 1.0) == pytest.approx(202.5, abs=3.0)


def test_ardupilot_rcmap_moves_the_throttle_to_another_channel():
    sim, net, c = airborne("ardupilot", "ALT_HOLD")
    set_param(c, "RCMAP_THROTTLE", 1)
    set_param(c, "RCMAP_ROLL", 3)
    fly(c, rc(ch1=2000, ch3=1500), 6.0)
    assert sim.fleet.ws[0][rec.VZ] == pytest.approx(-2.5, abs=0.05)


def test_an_override_of_zero_releases_the_channel_and_overrides_expire_after_rc_override_time():
    sim, net, c = airborne("ardupilot", "ALT_HOLD")
    fly(c, rc(ch3=2000), 2.0)
    fly(c, rc(ch3=0, ch1=1500), 3.0)  # released: centred, so it holds
    assert abs(sim.fleet.ws[0][rec.VZ]) < 0.1


def test_sticks_in_a_mode_that_takes_none_change_nothing():
    sim, net, c = airborne("px4")  # Hold
    w = sim.fleet.ws[0]
    here = (w[rec.X], w[rec.Y], w[rec.Z])
    fly(c, joystick(x=1000, z=1000), 3.0)
    assert math.dist(here, (w[rec.X], w[rec.Y], w[rec.Z])) < 0.01


def test_position_mode_takes_off_from_the_ground_on_throttle():
    sim, net, c = make()
    enter(c, "px4", "POSCTL")
    assert cmd(c, 400, 1) == 0
    fly(c, joystick(), 2.0)
    assert sim.fleet.landed(0)  # mid-stick on the ground: it stays down, at idle
    fly(c, joystick(z=1000), 3.0)
    assert sim.fleet.ws[0][rec.Z] < -3.0


# --- bad input and the stick source ----------------------------------------------------------------
def test_out_of_range_sticks_are_refused_counted_and_reported_and_the_last_good_ones_kept():
    sim, net, c = airborne(mode="POSCTL")
    fly(c, joystick(z=1000), 1.0)
    c.take()
    fly(c, joystick(x=5000), 0.3)  # shorter than COM_RC_LOSS_T: refused input is not input
    said = texts(c)
    assert "Stick input rejected: MANUAL_CONTROL x = 5000 is outside [-1000, 1000] (1 so far)" in said
    assert sim.vehicles[0].manual.rejected == 6
    assert sim.fleet.ws[0][rec.VZ] < -2.5  # still climbing on the last good sticks
    sim, net, c = airborne("ardupilot", "ALT_HOLD")
    fly(c, rc(ch3=3000), 0.05)
    assert "Stick input rejected: RC_CHANNELS_OVERRIDE chan3 = 3000 is outside 800..2200 (1 so far)" in texts(c)


@pytest.mark.parametrize("in_mode, flies_joystick, flies_rc", [(0, False, True), (1, True, False),
                                                              (4, False, False)])
def test_px4_com_rc_in_mode_selects_the_stick_source(in_mode, flies_joystick, flies_rc):
    for msg, flies in ((joystick(z=1000), flies_joystick), (rc(ch3=2000), flies_rc)):
        sim, net, c = airborne(mode="POSCTL")
        set_param(c, "COM_RC_IN_MODE", in_mode)
        fly(c, msg, 3.0)
        assert bool(sim.fleet.ws[0][rec.VZ] < -2.0) is flies, (in_mode, msg)


def test_px4_com_rc_in_mode_3_keeps_the_first_source():
    sim, net, c = airborne(mode="POSCTL")
    fly(c, joystick(z=500), 1.0)
    fly(c, rc(ch3=2000), 3.0)  # a second source is not taken
    assert abs(sim.fleet.ws[0][rec.VZ]) < 0.1


# --- RC_CHANNELS -----------------------------------------------------------------------------------
def _rc_channels(c, seconds, msg=None):
    c.take()
    if msg is None:
        c.net.run(seconds)
    else:
        fly(c, msg, seconds)
    return c.take("RC_CHANNELS")


def test_px4_rc_channels_report_the_joystick_at_5_hz_and_nothing_without_sticks():
    sim, net, c = airborne(mode="POSCTL")
    idle = _rc_channels(c, 1.0)
    assert abs(len(idle) - 5) <= 1 and idle[-1].chancount == 0 and idle[-1].chan1_raw == 65535
    got = _rc_channels(c, 1.0, joystick(x=500, y=-1000, z=750, r=200))[-1]
    assert got.chancount == 4 and got.rssi == 255
    # RC_MAP_ROLL 1, PITCH 2 (forward stick low), THROTTLE 3, YAW 4
    assert (got.chan1_raw, got.chan2_raw, got.chan3_raw, got.chan4_raw) == (1000, 1250, 1750, 1600)
    assert got.chan5_raw == 65535


def test_ardupilot_rc_channels_report_the_overrides_and_let_them_expire():
    sim, net, c = airborne("ardupilot", "ALT_HOLD")
    got = _rc_channels(c, 1.0, rc(ch3=1700, ch6=1900))
    assert abs(len(got) - 10) <= 1  # SERVO_OUTPUT_RAW's 10 Hz
    last = got[-1]
    assert (last.chan1_raw, last.chan3_raw, last.chan6_raw, last.chancount) == (1500, 1700, 1900, 6)
    later = _rc_channels(c, 3.5)[-1]  # RC_OVERRIDE_TIME 3 s: expired, no sticks in use
    assert later.chancount == 0 and later.chan3_raw == 65535
