"""Nothing a peer sends stops the simulator or puts a non-finite value into the vehicle's commands."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec
from quadsitl.mavlink.protocol import Link
from quadsitl.autopilot.loopback import Loopback
from quadsitl.autopilot.simulator import SimOptions, Simulator

floats = st.floats(allow_nan=True, allow_infinity=True, width=32)
SIM = Simulator(SimOptions(start_altitude_m=5), [Link("api")])
NET = Loopback(SIM)
PEER = NET.peer(0)


def _sane():
    w = SIM.vehicles[0].row
    assert np.all(np.isfinite(w[rec.C_PHI : rec.C_MODE + 1])), w[rec.COMMANDS]
    assert SIM.counters.handler_errors == 0


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mask=st.integers(0, 255), q=st.lists(floats, min_size=4, max_size=4), rates=st.lists(floats, min_size=3, max_size=3),
       thrust=floats, thr_mode=st.sampled_from([0, 1]))
def test_any_attitude_target(mask, q, rates, thrust, thr_mode):
    SIM.fleet.set_param(0, "ATT_THR_MODE", thr_mode)
    SIM.vehicles[0].setpoint_t = SIM.t
    SIM.vehicles[0].set_mode(SIM.personality.mode("OFFBOARD"), SIM.t)
    PEER.send(M.MAVLink_set_attitude_target_message(0, 1, 1, mask, q, *rates, thrust))
    NET.run(0.01)
    _sane()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(frame=st.integers(0, 21), mask=st.integers(0, 4095), v=st.lists(floats, min_size=11, max_size=11))
def test_any_position_target(frame, mask, v):
    SIM.vehicles[0].setpoint_t = SIM.t
    SIM.vehicles[0].set_mode(SIM.personality.mode("OFFBOARD"), SIM.t)
    PEER.send(M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, *v))
    NET.run(0.01)
    _sane()


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(frame=st.integers(0, 21), mask=st.integers(0, 4095), lat=st.integers(-2**31, 2**31 - 1),
       lon=st.integers(-2**31, 2**31 - 1), v=st.lists(floats, min_size=9, max_size=9))
def test_any_global_position_target(frame, mask, lat, lon, v):
    SIM.vehicles[0].setpoint_t = SIM.t
    SIM.vehicles[0].set_mode(SIM.personality.mode("OFFBOARD"), SIM.t)
    PEER.send(M.MAVLink_set_position_target_global_int_message(0, 1, 1, frame, mask, lat, lon, *v))
    NET.run(0.01)
    _sane()


@settings(max_examples=300, deadline=None)
@given(cmd=st.sampled_from([16, 17, 20, 21, 22, 176, 192, 246, 400, 401, 410, 510, 511, 512, 520, 31000]),
       p=st.lists(floats, min_size=7, max_size=7))
def test_any_command_gets_exactly_one_ack(cmd, p):
    PEER.take()
    PEER.send(M.MAVLink_command_long_message(1, 1, cmd, 0, *p))
    acks = PEER.take("COMMAND_ACK")
    assert len(acks) == 1 and acks[0].command == cmd
    NET.run(0.01)
    _sane()


@settings(max_examples=200, deadline=None)
@given(data=st.binary(max_size=300))
def test_any_bytes(data):
    PEER.send_bytes(data)
    NET.run(0.01)
    _sane()


@settings(max_examples=200, deadline=None)
@given(name=st.sampled_from(["ATT_ROLL_P", "SIM_MASS", "ATT_THR_MODE", "SIM_MOT_DELAY", "COM_OF_LOSS_T", "NOPE"]),
       value=floats, ptype=st.sampled_from([M.MAV_PARAM_TYPE_REAL32, M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_UINT8]))
def test_any_param_set(name, value, ptype):
    PEER.send(M.MAVLink_param_set_message(1, 1, name.encode(), value, ptype))
    NET.run(0.01)
    _sane()
    c = SIM.vehicles[0].config
    assert c.plant.mass_kg > 0 and math.isfinite(c.gains.roll_p)


def test_shortest_decimal_near_the_float32_limit():
    import struct

    from quadsitl.autopilot.params_protocol import shortest_decimal

    # The largest float32: rounding it to fewer digits overflows float32 and must be skipped.
    top = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
    for v in (top, -top):
        assert struct.pack("<f", shortest_decimal(v)) == struct.pack("<f", v)
