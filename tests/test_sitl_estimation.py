"""The sensors and the filter seen over MAVLink (in memory): the estimate in the default telemetry,
the raw sensors and the filter's status on request, the truth as SIM_STATE, an autopilot deciding
on the estimate."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec
from quadsitl.core.params import Sensors, paper, realistic
from quadsitl.autopilot.params_protocol import int_to_bytewise_float
from test_sitl_core import cmd, make

SET_INTERVAL = M.MAV_CMD_SET_MESSAGE_INTERVAL


def _realistic(**sensors):
    c = realistic()
    return dataclasses.replace(c, sensors=dataclasses.replace(c.sensors, **sensors))


def test_default_telemetry_reports_the_estimate_and_sim_state_the_truth():
    sim, net, c = make(config=_realistic(), start_altitude_m=5.0)
    assert cmd(c, SET_INTERVAL, M.MAVLINK_MSG_ID_SIM_STATE, 100000) == M.MAV_RESULT_ACCEPTED
    net.run(3.0)
    c.take()
    net.run(0.2)
    lp = c.take("LOCAL_POSITION_NED")[-1]
    att = c.take("ATTITUDE")[-1]
    truth = c.take("SIM_STATE")[-1]
    est = sim.fleet.aux[0, rec.EO_X : rec.EO_X + 12]
    w = sim.fleet.ws[0]
    assert lp.x == pytest.approx(est[0], abs=1e-3) and lp.z == pytest.approx(est[2], abs=1e-3)
    assert att.roll == pytest.approx(est[6], abs=1e-6)
    assert truth.roll == pytest.approx(w[rec.PHI], abs=1e-6) and truth.vd == pytest.approx(w[rec.VZ], abs=1e-6)
    # They differ: the estimate is not the truth.
    assert abs(lp.x - w[rec.X]) + abs(lp.y - w[rec.Y]) > 1e-4
    assert abs(att.roll - truth.roll) > 1e-7


def test_the_paper_vehicle_reports_the_truth():
    sim, net, c = make(start_altitude_m=5.0)
    net.run(1.0)
    lp = c.take("LOCAL_POSITION_NED")[-1]
    assert lp.z == pytest.approx(sim.fleet.ws[0, rec.Z], abs=1e-3)


@pytest.mark.parametrize("name", ["HIGHRES_IMU", "SCALED_IMU", "SCALED_PRESSURE", "SIM_STATE"])
def test_raw_sensor_messages_are_off_by_default_and_streamable(name):
    msg_id = getattr(M, f"MAVLINK_MSG_ID_{name}")
    sim, net, c = make(config=_realistic())
    net.run(1.0)
    assert not c.take(name)
    assert cmd(c, SET_INTERVAL, msg_id, 50000) == M.MAV_RESULT_ACCEPTED
    net.run(1.0)
    assert 18 <= len(c.take(name)) <= 22


def test_local_position_ned_cov_is_the_filters_estimate_and_covariance():
    """Off by default; streamed, it carries the estimate of now and the filter's P in the message's
    order (x, y, z, vx, vy, vz, ax, ay, az; upper-right triangle, row by row)."""
    sim, net, c = make(config=_realistic(), start_altitude_m=5.0)
    net.run(1.0)
    assert not c.take("LOCAL_POSITION_NED_COV")
    assert cmd(c, SET_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED_COV, 100000) == M.MAV_RESULT_ACCEPTED
    net.run(1.0)
    msgs = c.take("LOCAL_POSITION_NED_COV")
    assert 9 <= len(msgs) <= 11
    m, a = msgs[-1], sim.fleet.aux[0]
    p = a[rec.EK_P0 : rec.EK_P0 + rec.EKF_N ** 2].reshape(rec.EKF_N, rec.EKF_N)
    f32 = lambda v: float(np.float32(v))  # noqa: E731
    assert m.estimator_type == M.MAV_ESTIMATOR_TYPE_AUTOPILOT
    assert (m.x, m.y, m.vz) == (f32(a[rec.EO_X]), f32(a[rec.EO_Y]), f32(a[rec.EO_VZ]))
    # Row x: x-x, x-y, x-z, x-vx …; row vx starts at 9 + 8 + 7 = 24; row ax at 39.
    assert (m.covariance[0], m.covariance[1], m.covariance[3]) == (f32(p[6, 6]), f32(p[6, 7]), f32(p[6, 3]))
    assert (m.covariance[24], m.covariance[26]) == (f32(p[3, 3]), f32(p[3, 5]))
    assert m.covariance[39] > 0.0 and m.covariance[40] == 0.0 and m.covariance[6] == 0.0
    assert 0.0 < m.covariance[0] < 1.0  # a GNSS-aided filter: well under a metre²
    assert abs(m.az) < 0.5 and abs(m.ax) < 0.5  # hovering: no acceleration in NED (gravity removed)


def test_local_position_ned_cov_needs_the_filter():
    sim, net, c = make()
    assert cmd(c, SET_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED_COV, 100000) == M.MAV_RESULT_UNSUPPORTED


def test_the_imu_reads_gravity_with_its_noise_and_bias():
    sim, net, c = make(config=_realistic())
    cmd(c, SET_INTERVAL, M.MAVLINK_MSG_ID_HIGHRES_IMU, 10000)
    net.run(2.0)
    imu = c.take("HIGHRES_IMU")
    zs = [m.zacc for m in imu]
    assert sum(zs) / len(zs) == pytest.approx(-9.81, abs=0.2)
    assert len(set(zs)) > len(zs) // 2  # noisy
    assert 900 < imu[-1].abs_pressure < 1000  # hPa at 488 m
    # The magnetometer: the home field, about 0.48 gauss.
    assert math.hypot(imu[-1].xmag, imu[-1].ymag, imu[-1].zmag) == pytest.approx(0.48, abs=0.02)


def test_gps_raw_int_is_the_receivers_fix():
    sim, net, c = make(config=_realistic(gps_sats=9, gps_hdop=1.3))
    net.run(2.5)
    gps = c.take("GPS_RAW_INT")[-1]
    assert (gps.fix_type, gps.satellites_visible, gps.eph) == (3, 9, 130)


@pytest.mark.parametrize("personality,name", [("px4", "ESTIMATOR_STATUS"), ("ardupilot", "EKF_STATUS_REPORT")])
def test_the_filters_status_in_each_autopilots_message(personality, name):
    sim, net, c = make(personality, config=_realistic())
    assert cmd(c, SET_INTERVAL, getattr(M, f"MAVLINK_MSG_ID_{name}"), 200000) == M.MAV_RESULT_ACCEPTED
    net.run(2.0)
    status = c.take(name)[-1]
    assert status.flags & M.ESTIMATOR_POS_HORIZ_ABS and status.flags & M.ESTIMATOR_ATTITUDE
    ratio = status.pos_horiz_ratio if name == "ESTIMATOR_STATUS" else status.pos_horiz_variance
    assert 0.0 < ratio < 1.0
    other = "EKF_STATUS_REPORT" if personality == "px4" else "ESTIMATOR_STATUS"
    assert cmd(c, SET_INTERVAL, getattr(M, f"MAVLINK_MSG_ID_{other}"), 200000) == M.MAV_RESULT_UNSUPPORTED


def test_takeoff_is_complete_when_the_estimate_says_so():
    """The autopilot decides on what it knows: takeoff ends when the estimate reaches the altitude."""
    sim, net, c = make(config=_realistic())
    net.run(1.0)
    v = sim.vehicles[0]
    assert sim.fleet.flies_on_estimate(0)
    assert cmd(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert cmd(c, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, 5.0) == M.MAV_RESULT_ACCEPTED
    for _ in range(200):
        net.run(0.1)
        if any("Takeoff complete" in m.text for m in c.take("STATUSTEXT")):
            break
    else:
        pytest.fail("no takeoff complete")
    goal = v._takeoff_z  # PX4: MIS_TAKEOFF_ALT above where it stood (5 m AMSL is below home)
    assert abs(v.nav[rec.Z] - goal) < 0.15, (v.nav[rec.Z], goal)  # the decision's input
    assert abs(sim.fleet.ws[0, rec.Z] - goal) < 1.0  # the truth is near


def test_sim_est_truth_flies_and_reports_the_truth():
    sim, net, c = make(config=_realistic(truth_control=1), start_altitude_m=5.0)
    net.run(1.0)
    lp = c.take("LOCAL_POSITION_NED")[-1]
    assert lp.x == pytest.approx(sim.fleet.ws[0, rec.X], abs=1e-4)


def test_sensors_switch_on_by_parameter():
    sim, net, c = make(config=paper())
    assert sim.fleet.aux.shape[1] == 0
    c.send(M.MAVLink_param_set_message(1, 1, b"SIM_SENSORS", int_to_bytewise_float(1),
                                       M.MAV_PARAM_TYPE_INT32))
    net.run(1.0)
    assert sim.fleet.aux.shape[1] == rec.AUX_WIDTH and sim.fleet.flies_on_estimate(0)
    assert sim.fleet.aux[0, rec.SN_TICK] > 50
    assert Sensors().enabled == 0


# --- pre-arm checks and failure injection -----------------------------------------------------------
INJECT = M.MAV_CMD_INJECT_FAILURE
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM


def _texts(c):
    return [m.text for m in c.take("STATUSTEXT")]


def _enable_injection(c):
    c.send(M.MAVLink_param_set_message(1, 1, b"SYS_FAILURE_EN", int_to_bytewise_float(1),
                                       M.MAV_PARAM_TYPE_INT32))
    c.take("PARAM_VALUE")


def test_inject_failure_is_refused_unless_sys_failure_en():
    sim, net, c = make(config=_realistic())
    net.run(0.5)
    c.take()
    assert cmd(c, INJECT, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OFF, 0) == M.MAV_RESULT_DENIED
    assert "Failure injection disabled" in _texts(c)
    _enable_injection(c)
    assert cmd(c, INJECT, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OFF, 0) == M.MAV_RESULT_ACCEPTED
    # One instance of each sensor: a second is not there to fail.
    assert cmd(c, INJECT, M.FAILURE_UNIT_SENSOR_MAG, M.FAILURE_TYPE_DELAYED, 2) == M.MAV_RESULT_UNSUPPORTED
    assert cmd(c, INJECT, M.FAILURE_UNIT_SENSOR_MAG, M.FAILURE_TYPE_DELAYED, 0) == M.MAV_RESULT_ACCEPTED
    # The motors are a unit of the same table (autopilot/motor_failures.py).
    assert cmd(c, INJECT, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, 1) == M.MAV_RESULT_ACCEPTED
    sim_paper, net_paper, c_paper = make()
    _enable_injection(c_paper)
    assert cmd(c_paper, INJECT, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OFF, 0) == M.MAV_RESULT_DENIED


@pytest.mark.parametrize("personality,refusal", [("px4", "Preflight Fail: GPS fix too low"),
                                                 ("ardupilot", "PreArm: GPS 1: Bad fix")])
def test_no_3d_fix_refuses_arming_and_clears_the_gps_health_bit(personality, refusal):
    from quadsitl.autopilot import failure_injection as fi

    sim, net, c = make(personality, config=_realistic())
    sim.sinks.append(fi.Schedule(sim, fi.parse("gps:off@1s")))
    net.run(0.5)
    assert c.take("SYS_STATUS")[-1].onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
    net.run(1.5)
    c.take()
    net.run(1.0)
    assert c.take("GPS_RAW_INT")[-1].fix_type == 0
    health = c.take("SYS_STATUS")[-1].onboard_control_sensors_health
    assert not health & M.MAV_SYS_STATUS_SENSOR_GPS and not health & M.MAV_SYS_STATUS_PREARM_CHECK
    assert cmd(c, ARM, 1) == M.MAV_RESULT_DENIED
    assert refusal in _texts(c)
    fi.inject(sim.vehicles[0], M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OK, 0)
    net.run(1.0)
    assert cmd(c, ARM, 1) == M.MAV_RESULT_ACCEPTED


def test_a_gyro_that_is_off_refuses_arming_a_forced_arm_goes_through():
    sim, net, c = make(config=_realistic())
    _enable_injection(c)
    assert cmd(c, INJECT, M.FAILURE_UNIT_SENSOR_GYRO, M.FAILURE_TYPE_OFF, 1) == M.MAV_RESULT_ACCEPTED
    net.run(0.5)
    c.take()
    assert cmd(c, ARM, 1) == M.MAV_RESULT_DENIED
    assert "Preflight Fail: No valid data from Gyro 0" in _texts(c)
    assert cmd(c, ARM, 1, 21196) == M.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize("personality,unit,text", [
    # PX4 1.15 commander HealthAndArmingChecks/checks/{gyro,accelerometer,magnetometer,baro}Check.cpp:
    # a sensor that was there and sends no valid data (its "... Sensor 0 missing" is for one that
    # never appeared); ArduCopter 4.5 AP_Arming.cpp ins_checks, compass_checks, barometer_checks
    # (AP_Baro::arming_checks: "Baro: not healthy") and gps_checks.
    ("px4", "gyro", "Preflight Fail: No valid data from Gyro 0"),
    ("px4", "accel", "Preflight Fail: No valid data from Accel 0"),
    ("px4", "mag", "Preflight Fail: No valid data from Compass 0"),
    ("px4", "baro", "Preflight Fail: No valid data from Baro 0"),
    ("px4", "gps", "Preflight Fail: GPS fix too low"),
    ("ardupilot", "gyro", "PreArm: Gyros not healthy"),
    ("ardupilot", "accel", "PreArm: Accels not healthy"),
    ("ardupilot", "mag", "PreArm: Compass not healthy"),
    ("ardupilot", "baro", "PreArm: Baro: not healthy"),
    ("ardupilot", "gps", "PreArm: GPS 1: Bad fix"),
])
def test_a_sensor_that_is_off_refuses_arming_in_the_autopilots_words(personality, unit, text):
    from quadsitl.autopilot import failure_injection as fi

    sim, net, c = make(personality, config=_realistic())
    sim.sinks.append(fi.Schedule(sim, fi.parse(f"{unit}:off@0.1")))
    net.run(0.5)
    c.take()
    assert cmd(c, ARM, 1) != M.MAV_RESULT_ACCEPTED
    assert text in _texts(c)


def test_a_wrong_gps_is_gated_out_and_reported_unstable():
    """50 m off: the filter's innovation gate refuses every fix (test ratio > 1), ESTIMATOR_STATUS
    shows it and arming says why."""
    sim, net, c = make(config=_realistic())
    _enable_injection(c)
    net.run(2.0)
    assert cmd(c, INJECT, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_WRONG, 0) == M.MAV_RESULT_ACCEPTED
    cmd(c, SET_INTERVAL, M.MAVLINK_MSG_ID_ESTIMATOR_STATUS, 100000)
    net.run(1.0)
    assert c.take("ESTIMATOR_STATUS")[-1].pos_horiz_ratio > 1.0
    assert abs(sim.fleet.aux[0, rec.EO_X] - sim.fleet.ws[0, rec.X]) < 1.0  # not followed
    c.take()
    assert cmd(c, ARM, 1) == M.MAV_RESULT_DENIED
    assert "Preflight Fail: horizontal position unstable" in _texts(c)


@pytest.mark.parametrize("unit,kind,column", [("mag", "stuck", rec.SN_MAG_X), ("baro", "stuck", rec.SN_BARO)])
def test_a_stuck_sensor_repeats_its_last_reading(unit, kind, column):
    from quadsitl.autopilot import failure_injection as fi

    sim, net, c = make(config=_realistic())
    sim.sinks.append(fi.Schedule(sim, fi.parse(f"{unit}:{kind}@0.5")))
    net.run(1.0)
    before = sim.fleet.aux[0, column]
    net.run(1.0)
    assert sim.fleet.aux[0, column] == before


_HOME_LAT, _HOME_LON = 47.397742, 8.545594


@functools.lru_cache(maxsize=None)
def _reposition_flight(spec: str, seconds: float = 4.0):
    """A hover at 10 m, a reposition 30 m north at 0.5 s and the failures of `spec` (--inject's
    grammar): the worst of each test ratio ESTIMATOR_STATUS reported after 1 s, and the GPS_RAW_INT
    fixes with the true north position at each (latitude in 1e-7 degrees, metres)."""
    from quadsitl.autopilot import failure_injection as fi

    sim, net, c = make(config=_realistic(), start_altitude_m=10.0)
    if spec:
        sim.sinks.append(fi.Schedule(sim, fi.parse(spec)))
    for msg_id in (M.MAVLINK_MSG_ID_ESTIMATOR_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT):
        cmd(c, SET_INTERVAL, msg_id, 100000)
    net.run(0.5)
    cmd(c, M.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan, _HOME_LAT + 30 / 111320, _HOME_LON, 498.0)
    net.run(0.5)
    c.take()
    worst = dict.fromkeys(("pos_horiz_ratio", "vel_ratio", "mag_ratio", "pos_vert_ratio"), 0.0)
    fixes = []
    for _ in range(round(seconds / 0.1)):
        net.run(0.1)
        for m in c.take("ESTIMATOR_STATUS"):
            for k in worst:
                worst[k] = max(worst[k], getattr(m, k))
        fixes += [(m.lat, m.lon, float(sim.fleet.ws[0, rec.X])) for m in c.take("GPS_RAW_INT")]
    return worst, fixes


def _north_m(lat_e7: int) -> float:
    return math.radians(lat_e7 * 1e-7 - _HOME_LAT) * 6378137.0


@pytest.mark.parametrize("spec,ratio", [("gps:stuck@1", "pos_horiz_ratio"), ("gps:garbage@1", "pos_horiz_ratio"),
                                        ("gyro:delayed@1", "mag_ratio"), ("accel:delayed@1", "vel_ratio")])
def test_the_filter_rejects_a_failed_sensor_and_a_healthy_one_it_does_not(spec, ratio):
    """The innovation gate refuses what the failed sensor says (test ratio > 1, in ESTIMATOR_STATUS);
    the same check on the healthy flight finds nothing."""
    worst, _ = _reposition_flight(spec)
    assert worst[ratio] > 1.0, worst
    healthy, _ = _reposition_flight("")
    assert healthy[ratio] <= 1.0, healthy


def test_a_stuck_gps_repeats_its_fix_while_the_vehicle_moves():
    _, fixes = _reposition_flight("gps:stuck@1")
    late = fixes[len(fixes) // 3 :]  # the fixes queued before 1 s have arrived
    assert len({(lat, lon) for lat, lon, _ in late}) == 1
    assert late[-1][2] - late[0][2] > 5.0  # while the truth moved north
    _, healthy = _reposition_flight("")
    assert len({(lat, lon) for lat, lon, _ in healthy[len(healthy) // 3 :]}) > 1


def test_a_gps_sending_garbage_reports_wild_positions():
    _, fixes = _reposition_flight("gps:garbage@1")
    late = fixes[len(fixes) // 3 :]
    wild = [abs(_north_m(lat) - x) > 20.0 for lat, _, x in late]
    assert sum(wild) > len(wild) // 2
    _, healthy = _reposition_flight("")
    assert not any(abs(_north_m(lat) - x) > 20.0 for lat, _, x in healthy[len(healthy) // 3 :])


@pytest.mark.parametrize("unit,field", [("gyro", "xgyro"), ("accel", "xacc"), ("mag", "xmag"),
                                        ("baro", "pressure_alt")])
def test_a_delayed_sensor_reads_each_sample_imu_delay_ticks_late(unit, field):
    """Flying on the truth (the filter beside), the flight is the same with the failure: the delayed
    unit's HIGHRES_IMU readings are the healthy unit's of record.IMU_DELAY ticks before."""
    from quadsitl.autopilot import failure_injection as fi

    series = []
    for spec in ("", f"{unit}:delayed@0.5"):
        sim, net, c = make(config=_realistic(truth_control=1), start_altitude_m=10.0)
        if spec:
            sim.sinks.append(fi.Schedule(sim, fi.parse(spec)))
        cmd(c, SET_INTERVAL, M.MAVLINK_MSG_ID_HIGHRES_IMU, 10000)
        cmd(c, M.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan, _HOME_LAT + 30 / 111320, _HOME_LON, 498.0)
        net.run(1.5)
        series.append({m.time_usec: getattr(m, field) for m in c.take("HIGHRES_IMU")})
    healthy, delayed = series
    d_us = rec.IMU_DELAY * 10000
    late = [t for t in delayed if t >= 800000]
    assert late and all(delayed[t] == healthy[t - d_us] for t in late)
    assert any(delayed[t] != healthy[t] for t in late)


def test_the_inject_grammar():
    from quadsitl.autopilot import failure_injection as fi

    s = fi.parse("gps:off@20s, mag:stuck@5")
    assert [(x.t, x.unit, x.failure_type) for x in s] == [
        (5.0, M.FAILURE_UNIT_SENSOR_MAG, M.FAILURE_TYPE_STUCK), (20.0, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OFF)]
    for bad, why in (("gps:off", "expected UNIT:TYPE@TIME"), ("sonar:off@1", "unknown unit"),
                     ("gps:melted@1", "unknown failure type")):
        with pytest.raises(ValueError, match=why):
            fi.parse(bad)


def test_ardupilot_sim_gps_disable_is_the_gps_failure():
    sim, net, c = make("ardupilot", config=_realistic())
    net.run(0.5)
    c.send(M.MAVLink_param_set_message(1, 1, b"SIM_GPS_DISABLE", 1.0, M.MAV_PARAM_TYPE_INT32))
    assert c.take("PARAM_VALUE")[0].param_value == 1.0
    assert sim.vehicles[0].config.sensors.fail_gps == M.FAILURE_TYPE_OFF
    net.run(1.5)
    assert c.take("GPS_RAW_INT")[-1].fix_type == 0
    assert cmd(c, ARM, 1) == M.MAV_RESULT_DENIED
    assert "PreArm: GPS 1: Bad fix" in _texts(c)


def test_a_scenario_timeline_injects_a_failure_by_parameter():
    from quadsitl.scenario import definition, runner

    doc = {"airframe": "realistic", "duration": 3.0,
           "setpoint": [{"t": 0.0, "z": -5.0, "x": 0.0}, {"t": 1.0, "SIM_FAIL_GPS": 1}]}
    scenario = definition.from_table(doc, "gps-off")
    result = runner.run(scenario)
    assert result.status == "ok" and "estimation" in result.metrics
    assert scenario.timeline[-1].params == (("SIM_FAIL_GPS", 1),)


def test_the_cli_refuses_a_bad_inject_with_the_grammar(capsys):
    from quadsitl.cli import main

    assert main(["sim", "--inject", "gps:melted@1", "--duration", "1"]) == 2
    assert "unknown failure type 'melted'" in capsys.readouterr().err


def test_rtl_and_landing_on_the_estimate_end_disarmed_at_home():
    """Takeoff, RTL, the land detector and auto-disarm, all deciding on the filter's estimate."""
    sim, net, c = make(config=_realistic(), start_altitude_m=10.0)
    net.run(1.0)
    sim.vehicles[0].home_ned = (20.0, 0.0, 0.0)  # home 20 m north: RTL has to fly there
    assert cmd(c, M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_ACCEPTED
    texts = []
    for _ in range(90):
        net.run(1.0)
        texts += _texts(c)
        if not sim.fleet.armed(0):
            break
    assert "RTL: landing at home" in texts and "Landing detected" in texts, texts
    assert not sim.fleet.armed(0) and sim.fleet.landed(0)
    assert math.hypot(sim.fleet.ws[0, rec.X] - 20.0, sim.fleet.ws[0, rec.Y]) < 3.0


def test_px4_without_gnss_for_5_s_descends_as_its_failsafe():
    """GPS off in Hold: after EKF2_NOAID_TOUT (5 s) without a fix fused the position is lost, Hold
    and its RTL fallback cannot run, and PX4's failsafe descends (AUTO_LAND in the HEARTBEAT)."""
    from quadsitl.autopilot import failure_injection as fi

    sim, net, c = make(config=_realistic(), start_altitude_m=10.0)
    sim.sinks.append(fi.Schedule(sim, fi.parse("gps:off@1")))
    net.run(5.5)
    assert "Failsafe activated" not in _texts(c)  # dead reckoning within the timeout
    net.run(1.0)
    assert "Failsafe activated" in _texts(c)
    assert sim.vehicles[0].mode.name == "AUTO_LAND"
    net.run(30.0)
    assert sim.fleet.landed(0) and not sim.fleet.armed(0)


def test_a_gated_out_gps_counts_as_lost_too():
    from quadsitl.autopilot import readings

    sim, net, c = make(config=_realistic(), start_altitude_m=10.0)
    _enable_injection(c)
    assert cmd(c, INJECT, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_WRONG, 0) == M.MAV_RESULT_ACCEPTED
    net.run(4.0)
    assert not readings.gnss_lost(sim.fleet, 0)
    net.run(2.0)
    assert readings.gnss_lost(sim.fleet, 0)


def test_inject_on_the_command_line_of_a_real_simulator():
    """`quadsitl sim --airframe realistic --inject gps:off@1` over UDP: the failure arrives at 1 s of
    simulated time and PX4's failsafe follows it."""
    from quadsitl.runtime.testing import SimProcess, free_udp_ports

    (port,) = free_udp_ports(1)
    with SimProcess("--airframe", "realistic", "--start-altitude", "10", "--speed", "4",
                    "--inject", "gps:off@1s", "--duration", "20",
                    "--mavlink", f"udpout:127.0.0.1:{port}") as sim:
        lines = sim.read_until("Failure injection: gps off", timeout=120)
        lines += sim.read_until("Failsafe activated", timeout=30)
    assert not any("Failsafe activated" in line for line in lines[:-1])


def _ardupilot_gps_garbage(**params):
    """An ArduCopter hovering in LOITER on the estimate at 10 m; its GNSS starts sending garbage
    (SIM_FAIL_GPS 3) after 1 s, and 2 s later the texts it said and its mode."""
    sim, net, c = make("ardupilot", config=_realistic(), start_altitude_m=10.0)
    for name, value in params.items():
        c.send(M.MAVLink_param_set_message(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))
        assert c.take("PARAM_VALUE")[0].param_value == pytest.approx(value)
    net.run(1.0)
    c.take()
    c.send(M.MAVLink_param_set_message(1, 1, b"SIM_FAIL_GPS", 3.0, M.MAV_PARAM_TYPE_INT32))
    net.run(0.95)
    early = _texts(c)
    net.run(1.05)
    return sim, early, early + _texts(c)


def test_ardupilot_ekf_failsafe_lands_after_a_second_of_bad_variances():
    """ekf_check.cpp: a GNSS the filter refuses puts its velocity and position variances over
    FS_EKF_THRESH; ten checks at 10 Hz later "EKF variance", and FS_EKF_ACTION 1 lands."""
    sim, early, texts = _ardupilot_gps_garbage()
    assert "EKF variance" not in early  # not before a second of bad checks
    assert "EKF variance" in texts and "EKF Failsafe: changed to LAND Mode" in texts, texts
    assert sim.vehicles[0].mode.name == "LAND"


def test_ardupilot_ekf_failsafe_action_alt_hold_and_threshold_0_off():
    sim, _early, texts = _ardupilot_gps_garbage(FS_EKF_ACTION=2)
    assert "EKF Failsafe: changed to ALT_HOLD Mode" in texts and sim.vehicles[0].mode.name == "ALT_HOLD"
    sim, _early, texts = _ardupilot_gps_garbage(FS_EKF_THRESH=0.0)
    assert "EKF variance" not in texts and sim.vehicles[0].mode.name == "LOITER"


def test_ardupilot_ekf_over_threshold_counts_as_ekf_check_does():
    from quadsitl.autopilot.ekf_failsafe import over_threshold
    from quadsitl.autopilot.readings import FilterStatus

    def status(vel, pos, mag):  # variances, as EKF_STATUS_REPORT: √ of the test ratios
        return FilterStatus(vel ** 2, pos ** 2, 0.0, mag ** 2, 0.0, 0.0, True)

    assert over_threshold(status(1.6, 0.0, 0.0), 0.8)  # the velocity at twice the threshold alone
    assert not over_threshold(status(1.5, 0.0, 0.0), 0.8)
    assert over_threshold(status(0.8, 0.0, 0.8), 0.8) and over_threshold(status(0.0, 0.8, 0.8), 0.8)
    assert not over_threshold(status(0.0, 5.0, 0.0), 0.8)  # the position alone is not enough
