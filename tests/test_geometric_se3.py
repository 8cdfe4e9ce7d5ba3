"""The SE(3) form of the geometric controller (ATT_CTRL 2, control/geometric.py): with a horizontal
position or velocity target the thrust is the desired force projected on the body z axis,
f = F·R e3 with F = m·g·e3 − m·a_d, and the desired attitude is F's direction at the reference yaw;
and the geometric controller on a vehicle with simulated sensors acts on the filter's quaternion."""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.autopilot import setpoints
from quadsitl.autopilot.params_protocol import int_to_bytewise_float
from quadsitl.core import record as rec
from quadsitl.core.attitude import quat_from_euler
from quadsitl.core.fleet import Fleet
from quadsitl.core.params import paper
from test_sitl_core import make, set_param, start_offboard, stream

BODY = paper().replace_param("SIM_BODY", 1)
COLS = rec.columns("Z", "VX", "C_THETA", "I_ZVEL", "S_STATUS")


def test_the_se3_form_flies_a_position_step_over_mavlink():
    sim, net, c = make(start_altitude_m=3)
    set_param(c, "ATT_CTRL", int_to_bytewise_float(2), M.MAV_PARAM_TYPE_INT32)
    w = sim.vehicles[0].row
    assert w[rec.G_CTRL] == 2
    sp = M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0b110111111000, 6, -4, -3,
                                                         0, 0, 0, 0, 0, 0, 0, 0)
    start_offboard(c, sp)
    stream(c, sp, 15.0, 1.0)
    assert math.hypot(w[rec.X] - 6, w[rec.Y] + 4) < 0.2 and abs(w[rec.Z] + 3) < 0.05


def accelerate(controller: int, seconds: float = 4.0) -> np.ndarray:
    """From hover 50 m up, a velocity target of 10 m/s north at constant altitude: the outer loop
    asks for 8 m/s² at first, beyond its 20° tilt limit. The recorded COLS, (n + 1, len(COLS))."""
    fleet = Fleet(BODY.replace_param("ATT_CTRL", controller), dt=0.01)
    fleet.reset(0, [0, 0, -50] + [0] * 9, armed=True)
    w = fleet.ws[0]
    setpoints.apply_position(w, setpoints.PositionSetpoint(None, None, (10.0, 0.0), None, None,
                                                           None))
    out = fleet.record(round(seconds / 0.01), COLS)[:, 0]
    assert out[-1, 4] == rec.STATUS_OK
    return out


def altitude_error(out: np.ndarray) -> float:
    return float(np.abs(out[:, 0] + 50.0).max())


def test_the_se3_thrust_holds_the_altitude_through_a_tilted_acceleration():
    se3 = accelerate(2)
    assert abs(se3[-1, 1] - 10.0) < 0.1  # the velocity reached
    # The desired attitude is F's direction, tilted to the outer loop's limit and no further.
    assert abs(math.degrees(se3[:, 2].min()) + 20.0) < 1e-9
    # f = F·R e3 keeps the vertical force m·g − PID while tilted: the ż loop's integral (its
    # slow part) has little to make up (it peaks at 0.044 m), and the altitude stays within 3.5 cm.
    assert np.abs(se3[:, 3]).max() < 0.06
    assert altitude_error(se3) < 0.035


def test_the_same_check_fails_on_the_attitude_form_whose_thrust_ignores_the_tilt():
    so3 = accelerate(1)
    # T = m·g − PID along body z gives T·cos(tilt) upward: the integral winds up to the lost
    # m·g·(1 − cos 20°) (to 0.18 m) and the altitude sags by more (6 cm).
    assert np.abs(so3[:, 3]).max() > 0.1
    assert altitude_error(so3) > 0.05


def test_without_a_horizontal_target_the_se3_form_is_the_attitude_form():
    outs = []
    for controller in (1, 2):
        fleet = Fleet(BODY.replace_param("ATT_CTRL", controller), dt=0.01)
        fleet.reset(0, [0, 0, -50] + [0] * 9, armed=True)
        fleet.ws[0, rec.C_PHI], fleet.ws[0, rec.C_THETA] = 0.4, -0.2
        outs.append(fleet.record(200, rec.columns("PHI", "THETA", "PSI", "Z", "U_T")))
    assert np.array_equal(outs[0], outs[1])


def first_roll_moment(on_filter: bool) -> float:
    """M1 of the first tick of a level-holding geometric vehicle with simulated sensors, whose
    filter's quaternion is set to 20° of roll while its Euler angles (the same estimate's other
    form) stay level: which of the two forms the controller reads decides the moment."""
    config = BODY.replace_param("ATT_CTRL", 1).replace_param("SIM_SENSORS", 1)
    if not on_filter:
        config = config.replace_param("SIM_EST_TRUTH", 1)
    fleet = Fleet(config, dt=0.01)
    fleet.reset(0, [0, 0, -50] + [0] * 9, armed=True)
    fleet.aux[0, rec.EO_QW : rec.EO_QW + 4] = quat_from_euler(math.radians(20.0), 0.0, 0.0)
    fleet.step(1)
    return float(fleet.ws[0, rec.U_M1])


def test_the_geometric_controller_acts_on_the_filters_quaternion():
    kr = BODY.gains.geo_kr
    # e_R = (sin 20°, 0, 0) from the quaternion; the rate term is the gyro's noise (≈ 1e-3 N·m).
    assert abs(first_roll_moment(True) + kr * math.sin(math.radians(20.0))) < 0.005
    # On the truth (SIM_EST_TRUTH 1) the filter's quaternion is not read: level, no moment.
    assert abs(first_roll_moment(False)) < 0.005
