"""The simulator's protocol and autopilot logic in memory: real MAVLink bytes, a hand-driven clock."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec
from quadsitl.core.params import NAMES
from quadsitl.mavlink.protocol import Link
from quadsitl.autopilot.loopback import Loopback
from quadsitl.autopilot.params_protocol import bytewise_float_to_int, int_to_bytewise_float
from quadsitl.core.attitude import quat_from_euler
from quadsitl.autopilot.simulator import SimOptions, Simulator

NAN = math.nan
PAPER_Q = quat_from_euler(math.radians(-10), math.radians(10), math.radians(10))


def make(personality="px4", **kw):
    sim = Simulator(SimOptions(personality=personality, **kw), [Link("gcs"), Link("api")])
    net = Loopback(sim)
    c = net.peer(1)
    c.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))  # the client makes itself known
    c.take()
    return sim, net, c


def cmd(c, command, *params, target=(1, 1)):
    p = list(params) + [0.0] * (7 - len(params))
    c.send(M.MAVLink_command_long_message(*target, command, 0, *p))
    acks = c.take("COMMAND_ACK")
    assert len(acks) == 1, f"expected one COMMAND_ACK for {command}, got {len(acks)}"
    assert acks[0].command == command
    return acks[0].result


def att_target(q=(1, 0, 0, 0), thrust=0.5, mask=7, rates=(0, 0, 0)):
    return M.MAVLink_set_attitude_target_message(0, 1, 1, mask, q, *rates, thrust)


def with_thrust_body(c, mask, q, rates, thrust, tb):
    """SET_ATTITUDE_TARGET bytes with the thrust_body extension (absent from pymavlink's dialect)."""
    m = M.MAVLink_set_attitude_target_message(0, 1, 1, mask, q, *rates, thrust)
    buf = m.pack(c.mav)
    payload = bytes(buf[10 : 10 + buf[1]]).ljust(39, b"\0") + struct.pack("<3f", *tb)
    header = bytearray(buf[:10])
    header[1] = len(payload)
    crc = M.x25crc(bytes(header[1:]) + payload)
    crc.accumulate(bytes([m.crc_extra]))
    return bytes(header) + payload + struct.pack("<H", crc.crc)


def start_offboard(c, sp):
    """A setpoint, then OFFBOARD (accepted because the setpoint is fresh)."""
    c.send(sp)
    assert cmd(c, 176, 129, 6, 0) == 0


def stream(c, sp, seconds, period):
    """Send sp every period seconds of simulated time for a while, as a client would."""
    for _ in range(round(seconds / period)):
        c.send(sp)
        c.net.run(period)


def set_param(c, name, value, ptype=M.MAV_PARAM_TYPE_REAL32):
    c.send(M.MAVLink_param_set_message(1, 1, name.encode(), value, ptype))
    return c.take("PARAM_VALUE")


def heartbeat(c):
    c.take()
    c.net.run(1.01)
    return c.take("HEARTBEAT")[-1]


# --- identity and heartbeat --------------------------------------------------------------------
def test_px4_heartbeat_identity_and_modes():
    sim, net, c = make()
    c.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    hb = heartbeat(c)
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4)
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert hb.custom_mode == 50593792 and hb.base_mode & 1 and not hb.base_mode & 128
    assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2 framing


def test_heartbeat_is_1hz_on_simulated_time():
    sim, net, c = make()
    net.run(0.5)
    c.take()
    net.run(10.0)
    assert len(c.take("HEARTBEAT")) == 10


def test_ardupilot_identity_modes_and_float_params():
    sim, net, c = make("ardupilot")
    c.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    hb = heartbeat(c)
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == 5  # LOITER
    assert cmd(c, 176, 1, 20) == M.MAV_RESULT_ACCEPTED  # GUIDED_NOGPS without a setpoint
    assert heartbeat(c).custom_mode == 20
    c.send(M.MAVLink_param_request_read_message(1, 1, b"ATT_THR_MODE", -1))
    pv = c.take("PARAM_VALUE")[0]
    assert pv.param_value == 1.0 and pv.param_type == M.MAV_PARAM_TYPE_INT32  # cast, climb-rate default
    pv = set_param(c, "GUID_OPTIONS", 8.0, M.MAV_PARAM_TYPE_INT32)[0]
    assert pv.param_value == 8.0 and sim.vehicles[0].config.setpoints.thrust_mode == 0


# --- commands ------------------------------------------------------------------------------------
def test_every_command_is_acked_unknown_ones_unsupported():
    sim, net, c = make()
    assert cmd(c, 31000, NAN, NAN) == M.MAV_RESULT_UNSUPPORTED
    assert cmd(c, M.MAV_CMD_REQUEST_MESSAGE, 435) == M.MAV_RESULT_UNSUPPORTED  # AVAILABLE_MODES
    assert cmd(c, M.MAV_CMD_REQUEST_MESSAGE, 148, NAN, NAN) == M.MAV_RESULT_ACCEPTED
    av = c.take("AUTOPILOT_VERSION")[0]
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert not av.capabilities & M.MAV_PROTOCOL_CAPABILITY_FTP
    assert cmd(c, M.MAV_CMD_REQUEST_MESSAGE, 242) == 0 and c.take("HOME_POSITION")
    assert cmd(c, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1) == 0 and c.take("AUTOPILOT_VERSION")
    # addressed to another component or system: not ours, no answer
    c.send(M.MAVLink_command_long_message(1, 2, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    c.send(M.MAVLink_command_long_message(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    assert c.take("COMMAND_ACK") == []


def test_ack_targets_the_requester():
    sim, net, c = make()
    c.send(M.MAVLink_command_long_message(1, 0, 400, 0, 1, NAN, NAN, NAN, NAN, NAN, NAN))
    ack = c.take("COMMAND_ACK")[0]
    assert (ack.target_system, ack.target_component, ack.result) == (255, 190, 0)
    assert sim.vehicles[0].armed


def test_arm_disarm_and_refusal_in_the_air():
    sim, net, c = make(start_altitude_m=5)
    assert sim.vehicles[0].armed and heartbeat(c).base_mode & 128
    assert cmd(c, 400, 0, NAN) == M.MAV_RESULT_DENIED
    assert sim.vehicles[0].armed
    assert any("Disarming denied" in m.text for m in c.take("STATUSTEXT"))
    assert cmd(c, 400, 0, 21196) == M.MAV_RESULT_ACCEPTED  # forced
    assert not sim.vehicles[0].armed and not heartbeat(c).base_mode & 128


def test_takeoff_hold_land_disarm():
    sim, net, c = make()
    home_alt = sim.telemetry[0].home.alt_m
    assert cmd(c, 22, 0, 0, 0, NAN, NAN, NAN, home_alt + 3) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert cmd(c, 400, 1) == 0
    assert cmd(c, 22, 0, 0, 0, NAN, NAN, NAN, home_alt + 3) == 0
    assert sim.vehicles[0].mode.name == "AUTO_TAKEOFF"
    net.run(1.0)
    assert c.last("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_TAKEOFF
    net.run(8.0)
    v = sim.vehicles[0]
    assert v.mode.name == "AUTO_LOITER" and abs(v.row[rec.Z] + 3) < 0.15
    net.run(5.0)
    assert abs(v.row[rec.Z] + 3) < 0.1 and math.hypot(v.row[rec.X], v.row[rec.Y]) < 0.05
    assert c.last("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_IN_AIR
    assert cmd(c, 21, 0, 0, 0, NAN) == 0
    net.run(10.0)
    texts = [m.text for m in c.take("STATUSTEXT")]
    assert v.landed and not v.armed and "Landed: disarmed" in texts
    assert v.mode.name == "AUTO_LOITER"


def test_rtl_returns_home_and_lands():
    """PX4's defaults: up to RTL_RETURN_ALT (60 m) first, home, down (≈ 80 s of simulated time)."""
    sim, net, c = make(start_altitude_m=3)
    w = sim.vehicles[0].row
    sp = M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0b110111111000, 6, -4, -3, 0, 0, 0, 0, 0, 0, 0, 0)
    start_offboard(c, sp)
    stream(c, sp, 12.0, 1.0)
    assert math.hypot(w[rec.X] - 6, w[rec.Y] + 4) < 0.5
    assert cmd(c, 20) == 0 and sim.vehicles[0].mode.name == "AUTO_RTL"
    highest = 0.0
    for _ in range(100):
        net.run(1.0)
        highest = max(highest, -float(w[rec.Z]))
    assert highest == pytest.approx(60.0, abs=0.5)
    assert math.hypot(w[rec.X], w[rec.Y]) < 0.5 and sim.vehicles[0].landed and not sim.vehicles[0].armed


# --- offboard ---------------------------------------------------------------------------------------
def test_offboard_needs_a_fresh_setpoint_not_a_duration():
    sim, net, c = make()
    assert cmd(c, 176, 129, 6, 0) == M.MAV_RESULT_TEMPORARILY_REJECTED
    c.send(att_target(thrust=0.0))
    c.send(att_target(thrust=0.0))
    assert cmd(c, 176, 129, 6, 0) == M.MAV_RESULT_ACCEPTED  # the MAVSDK start() sequence
    assert sim.vehicles[0].mode.name == "OFFBOARD"
    c.send(att_target(thrust=0.0))
    assert heartbeat(c).custom_mode == 393216


def test_offboard_loss_falls_back_to_hold_on_sim_time():
    sim, net, c = make(start_altitude_m=5)
    start_offboard(c, att_target(thrust=0.5))
    stream(c, att_target(thrust=0.5), 1.0, 0.05)  # 20 Hz for 1 s keeps it
    assert sim.vehicles[0].mode.name == "OFFBOARD"
    net.run(0.9)
    assert sim.vehicles[0].mode.name == "OFFBOARD"  # COM_OF_LOSS_T = 1.0 s not yet passed
    net.run(0.2)
    assert sim.vehicles[0].mode.name == "AUTO_LOITER"
    assert any("Failsafe" in m.text for m in c.take("STATUSTEXT"))
    assert heartbeat(c).custom_mode == 50593792


def test_offboard_loss_timeout_is_the_parameter():
    sim, net, c = make(start_altitude_m=5)
    set_param(c, "COM_OF_LOSS_T", 3.0)
    c.send(att_target())
    assert cmd(c, 176, 129, 6, 0) == 0
    net.run(2.5)
    assert sim.vehicles[0].mode.name == "OFFBOARD"
    net.run(0.6)
    assert sim.vehicles[0].mode.name == "AUTO_LOITER"


def run_paper(c, net, ticks=201):
    """Fly the paper's step from hover with telemetry at 100 Hz; returns (t0_ms, ATTITUDE, LPN by ms)."""
    assert cmd(c, 511, 30, 10000) == 0 and cmd(c, 511, 32, 10000) == 0 and cmd(c, 511, 83, 10000) == 0
    sp = att_target(PAPER_Q, 0.25)
    c.send(sp)
    assert cmd(c, 176, 129, 6, 0) == 0
    c.take()
    for k in range(ticks):
        if k % 2 == 0:
            c.send(sp)
        net.run(0.01)
    targets = c.take("ATTITUDE_TARGET")
    first = next(m.time_boot_ms for m in targets if abs(m.q[0] - PAPER_Q[0]) < 1e-6)
    t0 = first - 10  # the first sample after the tick that used the new reference
    att = {m.time_boot_ms - t0: m for m in c.take("ATTITUDE")}
    lpn = {m.time_boot_ms - t0: m for m in c.take("LOCAL_POSITION_NED")}
    return att, lpn


def offline_paper():
    """The offline scenario's (phi, theta, x, y) at t = 0, 0.01, …, 2 s."""
    from quadsitl.scenario import definition, runner

    r = runner.run(definition.paper())
    return r.state[:, [rec.PHI, rec.THETA, rec.X, rec.Y]]


def test_paper_scenario_through_the_byte_path_matches_offline():
    sim, net, c = make(start_altitude_m=5)
    set_param(c, "ATT_THR_MODE", int_to_bytewise_float(1), M.MAV_PARAM_TYPE_INT32)
    assert sim.vehicles[0].config.setpoints.thrust_mode == 1
    att, lpn = run_paper(c, net)
    ref = offline_paper()
    # float32 on the wire is the only difference
    roll = np.array([att[10 * k].roll for k in range(1, 201)])
    pitch = np.array([att[10 * k].pitch for k in range(1, 201)])
    assert np.max(np.abs(roll - ref[1:, 0])) < 1e-6 and np.max(np.abs(pitch - ref[1:, 1])) < 1e-6
    assert math.degrees(att[2000].roll) == pytest.approx(-9.72, abs=0.01)
    peak_k = int(np.argmax(pitch)) + 1
    assert peak_k == 60 and math.degrees(pitch.max()) == pytest.approx(11.0, abs=0.05)
    assert lpn[2000].x == pytest.approx(-2.70, abs=0.01) and lpn[2000].y == pytest.approx(-2.18, abs=0.01)


def test_collective_thrust_semantics():
    sim, net, c = make(start_altitude_m=5)  # px4: ATT_THR_MODE 0
    w = sim.vehicles[0].row
    t_max = sim.vehicles[0].config.plant.thrust_max_n
    c.send(att_target(thrust=0.7))
    assert cmd(c, 176, 129, 6, 0) == 0
    assert int(w[rec.C_MODE]) & rec.MODE_COLLECTIVE and w[rec.C_THRUST] == pytest.approx(0.7 * t_max)
    net.run(0.5)
    assert w[rec.VZ] < -0.5  # 0.7 · 24 N > m·g: climbs
    c.send(att_target(thrust=0.3))
    net.run(0.3)
    assert w[rec.U_T] == pytest.approx(0.3 * t_max)


def test_climb_rate_thrust_semantics():
    sim, net, c = make(start_altitude_m=5)
    set_param(c, "ATT_THR_MODE", int_to_bytewise_float(1), M.MAV_PARAM_TYPE_INT32)
    w = sim.vehicles[0].row
    c.send(att_target(thrust=0.5))
    assert cmd(c, 176, 129, 6, 0) == 0
    for thrust, zdot in ((0.5, 0.0), (0.25, 1.0), (0.0, 2.0), (1.0, -2.0), (0.75, -1.0)):
        c.send(att_target(thrust=thrust))
        assert w[rec.C_ZDOT] == pytest.approx(zdot)
    set_param(c, "ZVEL_MAX_UP", 3.0)
    c.send(att_target(thrust=1.0))
    assert w[rec.C_ZDOT] == pytest.approx(-3.0)
    for _ in range(40):
        c.send(att_target(thrust=1.0))
        net.run(0.05)
    assert w[rec.VZ] == pytest.approx(-3.0, abs=0.1)


@pytest.mark.parametrize("mask", [0, 7, 64 | 7, 128, 128 | 1 | 2, 128 | 7, 32 | 7])
def test_attitude_type_mask_cases(mask):
    sim, net, c = make(start_altitude_m=5)
    w = sim.vehicles[0].row
    q = quat_from_euler(math.radians(5), 0.0, 0.0)
    c.send(att_target(thrust=0.6))
    assert cmd(c, 176, 129, 6, 0) == 0
    before = w[rec.C_THRUST]
    c.send_bytes(with_thrust_body(c, mask, q, (0.0, 0.0, 0.2), 0.55, (0.0, 0.0, -0.45)))
    mode = int(w[rec.C_MODE])
    if mask & 128:
        assert w[rec.C_PHI] == pytest.approx(0.0, abs=1e-9)  # attitude ignored
        expect_rates = mask & 4 == 0
        assert bool(mode & rec.MODE_RATES) == expect_rates
        assert w[rec.C_R] == pytest.approx(0.2 if expect_rates else 0.0)
    else:
        assert w[rec.C_PHI] == pytest.approx(math.radians(5))
        assert w[rec.C_R] == pytest.approx(0.0 if mask & 4 else 0.2)
    if mask & 64:
        assert w[rec.C_THRUST] == before
    elif mask & 32:
        assert w[rec.C_THRUST] == pytest.approx(0.45 * sim.vehicles[0].config.plant.thrust_max_n)
    else:
        assert w[rec.C_THRUST] == pytest.approx(0.55 * sim.vehicles[0].config.plant.thrust_max_n)
    net.run(1.0)
    if mask == 128 | 1 | 2:  # yaw rate only: the heading turns at 0.2 rad/s
        assert sim.vehicles[0].row[rec.PSI] > 0.1


@pytest.mark.parametrize("bad", [
    dict(q=(NAN, 0, 0, 0)), dict(q=(2.0, 0, 0, 0)), dict(thrust=1.5), dict(thrust=math.inf),
    dict(thrust=NAN), dict(mask=128, rates=(NAN, 0, 0)), dict(mask=128, rates=(100.0, 0, 0)),
])
def test_bad_setpoints_rejected_whole_counted_reported(bad):
    sim, net, c = make(start_altitude_m=5)
    w = sim.vehicles[0].row
    good = quat_from_euler(math.radians(3), 0, 0)
    c.send(att_target(good, 0.5))
    assert cmd(c, 176, 129, 6, 0) == 0
    snapshot = w[rec.COMMANDS].copy()
    args = dict(q=good, thrust=0.9, mask=7, rates=(0, 0, 0)) | bad
    c.send(att_target(**args))
    assert np.array_equal(w[rec.COMMANDS], snapshot)
    assert sim.vehicles[0].setpoints_rejected == 1
    assert any("Setpoint rejected" in m.text for m in c.take("STATUSTEXT"))
    net.run(0.5)
    assert sim.vehicles[0].mode.name == "OFFBOARD"


def test_garbage_datagrams_are_counted_never_raised():
    sim, net, c = make()
    for junk in (b"", b"\x00" * 10, b"\xfd\x09garbage", bytes(range(256)), att_target().pack(c.mav)[:-3]):
        c.send_bytes(junk)
    assert sim.links[1].stats.rx_bad >= 3
    assert cmd(c, 400, 1) == 0  # still answering


def test_position_target_flies_through_the_outer_loop():
    sim, net, c = make(start_altitude_m=2)
    w = sim.vehicles[0].row
    pos_only = 0b100111111000
    sp = M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, pos_only, 3, 2, -4, 0, 0, 0, 0, 0, 0, 0.5, 0)
    start_offboard(c, sp)
    stream(c, sp, 15.0, 0.5)
    assert (w[rec.X], w[rec.Y], w[rec.Z]) == pytest.approx((3, 2, -4), abs=0.1)
    assert w[rec.PSI] == pytest.approx(0.5, abs=0.01)
    vel_only = 0b110111000111
    sp = M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, vel_only, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0)
    for _ in range(20):
        c.send(sp)
        net.run(0.25)
    assert w[rec.VX] == pytest.approx(1.0, abs=0.1) and w[rec.Z] == pytest.approx(-4, abs=0.1)
    bad = M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, pos_only, NAN, 2, -4, 0, 0, 0, 0, 0, 0, 0, 0)
    c.send(bad)
    assert sim.vehicles[0].setpoints_rejected == 1 and int(w[rec.C_MODE]) & rec.MODE_VEL_XY


def test_set_mode_message_as_qgc_sends_it():
    sim, net, c = make()
    c.send(M.MAVLink_set_mode_message(1, 1, 196608))  # POSCTL
    assert sim.vehicles[0].mode.name == "POSCTL"
    assert heartbeat(c).custom_mode == 196608


# --- parameters ------------------------------------------------------------------------------
def test_param_list_count_index_and_bytewise_ints():
    sim, net, c = make()
    c.send(M.MAVLink_param_request_list_message(1, 1))
    pvs = c.take("PARAM_VALUE")
    names = list(NAMES["px4"])
    assert [p.param_index for p in pvs] == list(range(len(names)))
    assert {p.param_count for p in pvs} == {len(names)}
    assert [p.param_id for p in pvs] == names
    thr = next(p for p in pvs if p.param_id == "ATT_THR_MODE")
    assert thr.param_type == M.MAV_PARAM_TYPE_INT32 and bytewise_float_to_int(thr.param_value) == 0
    mass = next(p for p in pvs if p.param_id == "SIM_MASS")
    assert mass.param_type == M.MAV_PARAM_TYPE_REAL32 and mass.param_value == pytest.approx(1.25)
    c.send(M.MAVLink_param_request_read_message(1, 1, b"", 3))
    assert c.take("PARAM_VALUE")[0].param_id == names[3]
    c.send(M.MAVLink_param_request_read_message(1, 1, b"zvel_p", -1))
    assert c.take("PARAM_VALUE")[0].param_value == pytest.approx(10.0)
    c.send(M.MAVLink_param_request_read_message(1, 1, b"_HASH_CHECK", -1))
    assert c.take("PARAM_VALUE") == []


def test_param_set_is_live_and_invalid_values_refused():
    sim, net, c = make()
    pv = set_param(c, "ATT_ROLL_P", 0.5)
    assert pv[0].param_value == pytest.approx(0.5) and sim.fleet.ws[0, rec.G_ROLL_P] == 0.5
    for bad in (-1.0, NAN, 1e9):
        pv = set_param(c, "ATT_ROLL_P", bad)
        assert pv[0].param_value == pytest.approx(0.5)  # echo of the unchanged value
        assert any("Param refused" in m.text for m in c.take("STATUSTEXT"))
    assert sim.fleet.ws[0, rec.G_ROLL_P] == 0.5
    assert set_param(c, "NO_SUCH_PARAM", 1.0) == []


def test_gain_change_changes_the_response():
    def roll_after_1s(kp):
        sim, net, c = make(start_altitude_m=5)
        set_param(c, "ATT_ROLL_P", kp)
        hover = 1.25 * 9.81 / sim.vehicles[0].config.plant.thrust_max_n
        sp = att_target(quat_from_euler(math.radians(-10), 0, 0), hover)
        start_offboard(c, sp)
        stream(c, sp, 1.0, 0.05)
        return math.degrees(sim.vehicles[0].row[rec.PHI])
    assert roll_after_1s(0.2) > roll_after_1s(0.8) + 1.0  # a stiffer loop gets closer to −10°


# --- FTP, missions, ping, timesync, intervals -----------------------------------------------------
def test_ftp_open_is_nak_file_not_found():
    sim, net, c = make()
    payload = bytearray(251)
    payload[0:2] = (41).to_bytes(2, "little")
    payload[2], payload[3], payload[4] = 0, 4, 30
    payload[12:42] = b"@PARAM/param.pck?withdefaults=1"[:30]
    c.send(M.MAVLink_file_transfer_protocol_message(0, 1, 1, list(payload)))
    r = bytes(c.take("FILE_TRANSFER_PROTOCOL")[0].payload)
    assert int.from_bytes(r[0:2], "little") == 42 and r[3] == 129 and r[5] == 4 and r[4] == 1 and r[12] == 10
    payload[3] = 1  # TerminateSession
    c.send(M.MAVLink_file_transfer_protocol_message(0, 1, 1, list(payload)))
    assert bytes(c.take("FILE_TRANSFER_PROTOCOL")[0].payload)[3] == 128


@pytest.mark.parametrize("mission_type", [0, 1, 2])
def test_mission_count_zero_same_type(mission_type):
    sim, net, c = make()
    c.send(M.MAVLink_mission_request_list_message(1, 1, mission_type))
    mc = c.take("MISSION_COUNT")[0]
    assert (mc.count, mc.mission_type, mc.target_system, mc.target_component) == (0, mission_type, 255, 190)
    c.send(M.MAVLink_mission_ack_message(1, 1, 0, mission_type))
    assert c.take("MISSION_ACK", "COMMAND_ACK") == []
    c.send(M.MAVLink_mission_clear_all_message(1, 1, mission_type))
    assert c.take("MISSION_ACK")[0].type == M.MAV_MISSION_ACCEPTED


def test_ping_and_timesync_answered():
    sim, net, c = make()
    net.run(1.0)
    c.send(M.MAVLink_ping_message(123, 7, 0, 0))
    p = c.take("PING")[0]
    assert (p.time_usec, p.seq, p.target_system, p.target_component) == (123, 7, 255, 190)
    c.send(M.MAVLink_timesync_message(0, 555))
    ts = c.take("TIMESYNC")[0]
    assert ts.ts1 == 555 and ts.tc1 == 1_000_000_000


def test_message_intervals_are_per_link():
    sim, net, c = make()
    gcs = net.peer(0, port=50001)
    gcs.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    assert cmd(c, 511, M.MAVLINK_MSG_ID_ATTITUDE, 100000) == 0  # API link: 10 Hz
    assert cmd(c, 511, M.MAVLINK_MSG_ID_VFR_HUD, -1) == 0
    net.run(0.05)
    c.take(), gcs.take()
    net.run(2.0)
    assert len(c.take("ATTITUDE")) == 20 and len(gcs.take("ATTITUDE")) == 100
    assert c.take("VFR_HUD") == [] and len(gcs.take("VFR_HUD")) == 8
    assert cmd(c, 511, M.MAVLINK_MSG_ID_ATTITUDE, 0) == 0  # back to the default
    net.run(0.01)
    c.take()
    net.run(1.0)
    assert len(c.take("ATTITUDE")) == 50
    assert cmd(c, 511, 9999, 1000) == M.MAV_RESULT_UNSUPPORTED
    assert cmd(c, 510, M.MAVLINK_MSG_ID_ATTITUDE) == 0 and c.take("MESSAGE_INTERVAL")[0].interval_us == 20000


def test_telemetry_set_is_complete_and_consistent():
    sim, net, c = make(start_altitude_m=5)
    net.run(2.0)
    got = {m.get_type(): m for m in c.take()}
    for t in ("HEARTBEAT", "SYS_STATUS", "ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED",
              "ATTITUDE_TARGET", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "EXTENDED_SYS_STATE",
              "HOME_POSITION", "SERVO_OUTPUT_RAW", "SYSTEM_TIME", "BATTERY_STATUS", "VFR_HUD"):
        assert t in got, t
    ss = got["SYS_STATUS"]
    for bit in (0x20, 0x1, 0x2, 0x4, M.MAV_SYS_STATUS_PREARM_CHECK):
        assert ss.onboard_control_sensors_present & bit and ss.onboard_control_sensors_health & bit
    g = got["GLOBAL_POSITION_INT"]
    assert g.relative_alt == 5000 and g.alt == 493000 and g.lat == 473977420
    assert got["GPS_RAW_INT"].fix_type == 3
    assert got["EXTENDED_SYS_STATE"].landed_state == M.MAV_LANDED_STATE_IN_AIR
    assert 1400 < got["SERVO_OUTPUT_RAW"].servo1_raw < 1800  # hovering rotors


def test_count_n_vehicles_one_fleet_distinct_sysids():
    sim, net, c = make(count=3, start_altitude_m=4)
    assert len(sim.fleet) == 3
    net.run(0.5)
    c.take()
    net.run(1.0)
    assert sorted(m.get_srcSystem() for m in c.take("HEARTBEAT")) == [1, 2, 3]
    assert cmd(c, 400, 0, 21196, target=(2, 1)) == 0
    assert [v.armed for v in sim.vehicles] == [True, False, True]
    net.run(1.0)
    assert sim.vehicles[1].row[rec.Z] > -4.5 and sim.vehicles[0].row[rec.Z] == pytest.approx(-4, abs=1e-6)


def test_sinks_see_every_tick_and_event():
    sim, net, c = make()
    seen = {"ticks": 0, "events": []}

    class Sink:
        def on_tick(self, t, fleet):
            seen["ticks"] += 1

        def on_event(self, t, text):
            seen["events"].append(text)

    sim.sinks.append(Sink())
    cmd(c, 400, 1)
    net.run(0.5)
    assert seen["ticks"] == 50 and any("Armed" in e for e in seen["events"])


# --- ArduPilot personality -----------------------------------------------------------------
def test_ardupilot_guided_takeoff_and_climb_rate_attitude_default():
    sim, net, c = make("ardupilot")
    v = sim.vehicles[0]
    assert cmd(c, 400, 1) == 0
    assert cmd(c, 22, 0, 0, 0, 0, 0, 0, 4.0) == M.MAV_RESULT_TEMPORARILY_REJECTED  # not in GUIDED
    assert cmd(c, 176, 1, 4) == 0  # GUIDED
    assert cmd(c, 22, 0, 0, 0, 0, 0, 0, 4.0) == 0  # param 7 relative, as ArduCopter
    net.run(8.0)
    assert v.mode.name == "GUIDED" and v.row[rec.Z] == pytest.approx(-4.0, abs=0.15)
    c.send(att_target(thrust=0.25))  # climb-rate semantics by default: descend at 1 m/s
    assert v.row[rec.C_ZDOT] == pytest.approx(1.0)


def test_ardupilot_setpoint_timeout_levels_in_guided():
    sim, net, c = make("ardupilot", start_altitude_m=5)
    v = sim.vehicles[0]
    assert cmd(c, 176, 1, 20) == 0  # GUIDED_NOGPS
    c.send(att_target(quat_from_euler(math.radians(5), 0, 0), 0.5))
    net.run(3.2)  # GUID_TIMEOUT = 3 s
    assert v.mode.name == "GUIDED_NOGPS" and any("timed out" in m.text for m in c.take("STATUSTEXT"))
    assert int(v.row[rec.C_MODE]) == rec.MODE_POS_Z and v.row[rec.C_PHI] == 0.0  # level, holding altitude
    c.send(att_target(quat_from_euler(math.radians(5), 0, 0), 0.5))  # a new setpoint resumes
    assert v.row[rec.C_PHI] == pytest.approx(math.radians(5))


def test_ardupilot_land_mode_stays_after_touchdown_and_is_not_armable():
    sim, net, c = make("ardupilot", start_altitude_m=1)
    v = sim.vehicles[0]
    assert cmd(c, 176, 1, 9) == 0  # LAND
    net.run(5.0)
    assert v.landed and not v.armed and v.mode.name == "LAND"
    assert cmd(c, 400, 1) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert cmd(c, 176, 1, 5) == 0 and cmd(c, 400, 1) == 0  # LOITER, then arm


def test_mode_requests_that_make_no_sense_are_refused():
    sim, net, c = make()
    assert cmd(c, 176, 0, 6, 0) == M.MAV_RESULT_DENIED  # no CUSTOM_MODE_ENABLED
    assert cmd(c, 176, 1, 42, 0) == M.MAV_RESULT_DENIED  # no such PX4 mode
    assert cmd(c, 176, 1, 4, 5) == M.MAV_RESULT_TEMPORARILY_REJECTED  # RTL while landed
    c.send(M.MAVLink_set_mode_message(1, 1, 12345))
    assert sim.vehicles[0].mode.name == "AUTO_LOITER"


def test_rate_option_keeps_stream_rates_in_simulated_time():
    sim, net, c = make(rate_hz=250.0)
    net.run(0.1)
    c.take()
    net.run(2.0)
    assert sim.dt == pytest.approx(0.004) and len(c.take("ATTITUDE")) == 100
    assert len(c.take("HEARTBEAT")) == 2


def test_command_int_is_handled_like_command_long():
    sim, net, c = make()
    c.send(M.MAVLink_command_int_message(1, 1, 0, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 1, NAN, NAN, NAN, 0, 0, NAN))
    c.send(M.MAVLink_command_int_message(1, 1, 0, 31000, 0, 0, 0, 0, 0, 0, 0, 0, 0))
    acks = c.take("COMMAND_ACK")
    assert [(a.command, a.result) for a in acks] == [(400, 0), (31000, M.MAV_RESULT_UNSUPPORTED)]
    home_alt = sim.telemetry[0].home.alt_m
    c.send(M.MAVLink_command_int_message(1, 1, 0, 22, 0, 0, NAN, 0, 0, NAN, 0, 0, home_alt + 4.0))
    assert c.take("COMMAND_ACK")[0].result == 0
    net.run(6.0)
    assert sim.vehicles[0].row[rec.Z] == pytest.approx(-4.0, abs=0.2)


def test_land_on_the_ground_disarmed_is_a_no_op():
    sim, net, c = make()
    assert cmd(c, 21) == 0 and sim.vehicles[0].mode.name == "AUTO_LOITER"
    assert cmd(c, 400, 1) == 0


def test_px4_int_params_bytewise_and_a_c_cast_script_is_understood():
    sim, net, c = make()
    set_param(c, "ATT_THR_MODE", int_to_bytewise_float(1), M.MAV_PARAM_TYPE_INT32)  # MAVSDK, MAVProxy, QGC
    assert sim.vehicles[0].config.setpoints.thrust_mode == 1
    set_param(c, "ATT_THR_MODE", 0.0, M.MAV_PARAM_TYPE_INT32)
    assert sim.vehicles[0].config.setpoints.thrust_mode == 0
    pv = set_param(c, "ATT_THR_MODE", 1.0, M.MAV_PARAM_TYPE_INT32)  # plain pymavlink: C cast
    assert sim.vehicles[0].config.setpoints.thrust_mode == 1 and bytewise_float_to_int(pv[0].param_value) == 1
    set_param(c, "ATT_THR_MODE", int_to_bytewise_float(7), M.MAV_PARAM_TYPE_INT32)  # out of range
    assert sim.vehicles[0].config.setpoints.thrust_mode == 1


def test_do_reposition_goes_to_a_geodetic_point_in_hold():
    sim, net, c = make(start_altitude_m=5)
    home = sim.telemetry[0].home
    target = home.offset(8.0, -6.0)
    c.send(M.MAVLink_command_int_message(1, 1, 0, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, NAN,
                                         int(round(target.lat_deg * 1e7)), int(round(target.lon_deg * 1e7)),
                                         home.alt_m + 7.0))
    assert c.take("COMMAND_ACK")[0].result == 0
    net.run(25.0)
    w = sim.vehicles[0].row
    assert (w[rec.X], w[rec.Y], w[rec.Z]) == pytest.approx((8.0, -6.0, -7.0), abs=0.2)
    assert sim.vehicles[0].mode.name == "AUTO_LOITER"
    sim2, net2, c2 = make()
    assert cmd(c2, M.MAV_CMD_DO_REPOSITION, -1, 0, 0, NAN, home.lat_deg, home.lon_deg, 500) == \
        M.MAV_RESULT_TEMPORARILY_REJECTED  # on the ground


def test_a_stopped_vehicle_is_reported_and_not_armable():
    sim, net, c = make(start_altitude_m=5)
    c.send(att_target(quat_from_euler(0, math.radians(80), 0), 0.5, mask=7))
    set_param(c, "SIM_TILT_GUARD", 30.0)
    assert cmd(c, 176, 129, 6, 0) == 0
    for _ in range(40):
        c.send(att_target(quat_from_euler(0, math.radians(29), 0), 0.5))
        set_param(c, "ATT_PITCH_P", 5.0)
        net.run(0.05)
    assert sim.fleet.status(0) == rec.STATUS_SINGULAR
    texts = c.take("STATUSTEXT")
    chunks = [m for m in texts if m.id != 0]
    assert "".join(m.text for m in sorted(chunks, key=lambda m: m.chunk_seq)) == \
        "Vehicle stopped: pitch reached the Euler-angle singularity guard"
    assert heartbeat(c).system_status == M.MAV_STATE_CRITICAL
    assert cmd(c, 400, 0, 21196) == 0 and cmd(c, 400, 1) == M.MAV_RESULT_DENIED


def test_guided_entered_with_an_old_setpoint_just_holds():
    sim, net, c = make("ardupilot", start_altitude_m=5)
    c.send(att_target(quat_from_euler(math.radians(5), 0, 0), 0.5))
    net.run(3.5)  # older than GUID_TIMEOUT
    c.take()
    assert cmd(c, 176, 1, 4) == 0
    net.run(0.5)
    assert not any("timed out" in m.text for m in c.take("STATUSTEXT"))
    assert sim.vehicles[0].row[rec.C_PHI] == pytest.approx(0.0, abs=1e-6)


def test_global_position_target_in_guided():
    sim, net, c = make("ardupilot", start_altitude_m=3)
    home = sim.telemetry[0].home
    goal = home.offset(-5.0, 4.0)
    assert cmd(c, 176, 1, 4) == 0
    pos_only = 0b110111111000
    sp_rel = M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, 6, pos_only, int(round(goal.lat_deg * 1e7)), int(round(goal.lon_deg * 1e7)), 6.0,
        0, 0, 0, 0, 0, 0, 0, 0)
    for _ in range(25):
        c.send(sp_rel)
        net.run(1.0)
    w = sim.vehicles[0].row
    assert (w[rec.X], w[rec.Y], w[rec.Z]) == pytest.approx((-5.0, 4.0, -6.0), abs=0.2)
    amsl = M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, 5, pos_only, int(round(goal.lat_deg * 1e7)), int(round(goal.lon_deg * 1e7)), home.alt_m + 4.0,
        0, 0, 0, 0, 0, 0, 0, 0)
    c.send(amsl)
    assert w[rec.C_Z] == pytest.approx(-4.0, abs=1e-3)
    bad = M.MAVLink_set_position_target_global_int_message(0, 1, 1, 6, pos_only, 95 * 10**7, 0, 5.0,
                                                           0, 0, 0, 0, 0, 0, 0, 0)
    c.send(bad)
    assert sim.vehicles[0].setpoints_rejected == 1


def test_reboot_returns_to_the_start_condition_keeping_parameters():
    sim, net, c = make()
    set_param(c, "ATT_ROLL_P", 0.4)
    assert cmd(c, 400, 1) == 0 and cmd(c, 22) == 0
    net.run(4.0)
    assert cmd(c, M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == M.MAV_RESULT_DENIED  # armed
    assert cmd(c, 400, 0, 21196) == 0
    net.run(3.0)
    assert cmd(c, M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == 0
    v = sim.vehicles[0]
    assert v.mode.name == "AUTO_LOITER" and not v.armed and v.row[rec.Z] == 0.0
    assert v.config.gains.roll_p == 0.4 and sim.fleet.ws[0, rec.G_ROLL_P] == 0.4
    assert cmd(c, 400, 1) == 0 and cmd(c, 22) == 0  # flies again
    net.run(3.0)
    assert sim.vehicles[0].row[rec.Z] < -1.0
