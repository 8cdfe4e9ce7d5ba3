"""Replies a client waits on, in memory: the log list, calibrations (PX4's "[cal]" texts on simulated
time, ArduCopter's answers and six-position accel calibration), GPS_GLOBAL_ORIGIN on request, PARAM_SET
of an unknown name; fire-and-forget messages consumed, unimplemented ones counted by name; what
AUTOPILOT_VERSION and SYS_STATUS advertise; and each personality's dialect."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M
from pymavlink.dialects.v20 import development

from quadsitl.mavlink import dialects
from quadsitl.autopilot import calibration
from tests.test_reliability_input import frame, statustexts
from tests.test_sitl_core import cmd, make

NAN = math.nan
CAL = M.MAV_CMD_PREFLIGHT_CALIBRATION
ACCEPTED, TEMP_REJECTED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED


def texts(c, reports: bool = False) -> list[str]:
    """STATUSTEXTs received so far, chunks joined; without the 1 Hz report of rejected input ("Input
    rejected in the last second: ...") unless `reports`."""
    return [t for t in statustexts(c) if reports or not t.startswith("Input rejected")]


# --- log list ------------------------------------------------------------------------------------
@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_log_request_list_is_answered_with_one_empty_entry(personality):
    _sim, _net, c = make(personality)
    c.send(M.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    (entry,) = c.take("LOG_ENTRY")
    assert (entry.id, entry.num_logs, entry.last_log_num, entry.size, entry.time_utc) == (0, 0, 0, 0, 0)
    assert entry.get_srcSystem() == 1 and entry.get_srcComponent() == 1


# --- GPS_GLOBAL_ORIGIN ---------------------------------------------------------------------------
@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_gps_global_origin_on_request_is_the_local_origin(personality):
    sim, net, c = make(personality)
    net.run(1.0)
    assert cmd(c, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, NAN, NAN) == ACCEPTED
    (o,) = c.take("GPS_GLOBAL_ORIGIN")
    home = sim.opts.home
    assert (o.latitude, o.longitude, o.altitude) == (round(home.lat_deg * 1e7), round(home.lon_deg * 1e7),
                                                     round(home.alt_m * 1e3))
    assert o.time_usec == (0 if personality == "px4" else sim.now_us)  # origin set at start / now
    assert cmd(c, M.MAV_CMD_GET_HOME_POSITION) == ACCEPTED  # ArduCopter sends the origin with home
    assert len(c.take("GPS_GLOBAL_ORIGIN")) == (personality == "ardupilot")


# --- PX4 calibration -----------------------------------------------------------------------------
def test_px4_gyro_calibration_plays_the_cal_sequence_on_simulated_time():
    _sim, net, c = make()
    assert cmd(c, CAL, 1, 0, 0, 0, 0, NAN, NAN) == ACCEPTED  # MAVSDK's calibrate_gyro
    assert cmd(c, CAL, 1, 0, 0, 0, 0) == TEMP_REJECTED  # one at a time
    net.run(1.0)
    first = texts(c)
    assert first[0] == "[cal] calibration started: 2 gyro" and "[cal] progress <0>" in first
    assert not any("done" in t for t in first)  # still running after 1 s
    net.run(1.5)
    rest = texts(c)
    assert rest[-1] == "[cal] calibration done: gyro"
    progress = [int(t[len("[cal] progress <"):-1]) for t in first + rest if t.startswith("[cal] progress")]
    assert progress == list(range(0, 101, 5))
    assert cmd(c, CAL, 1, 0, 0, 0, 0) == ACCEPTED  # free again


def test_px4_accel_calibration_finds_each_side_at_once_and_completes():
    _sim, net, c = make()
    assert cmd(c, CAL, 0, 0, 0, 0, 1) == ACCEPTED
    net.run(8.0)
    said = texts(c)
    assert said[0] == "[cal] calibration started: 2 accel" and said[-1] == "[cal] calibration done: accel"
    for side in calibration.SIDE_ORDER:  # the texts QGC and MAVSDK drive their side pictures with
        assert f"[cal] {side} orientation detected" in said
        assert f"[cal] {side} side done, rotate to a different side" in said
    assert "[cal] down side result: [0.000 0.000 -9.810]" in said
    assert said[1] == "[cal] pending: back front left right up down"


def test_px4_calibration_refused_armed_cancelled_by_zeros_unsupported_kinds():
    _sim, net, c = make(start_altitude_m=5)
    assert cmd(c, CAL, 1, 0, 0, 0, 0) == TEMP_REJECTED  # armed
    _sim, net, c = make()
    assert cmd(c, CAL, 0, 0, 0, 0, 0) == ACCEPTED and not texts(c)  # nothing to cancel
    assert cmd(c, CAL, 0, 0, 0, 1, 0) == M.MAV_RESULT_UNSUPPORTED  # RC calibration is not played
    assert cmd(c, CAL, 0, 1, 0, 0, 0) == ACCEPTED  # mag
    net.run(0.5)
    c.take()
    assert cmd(c, CAL, 0, 0, 0, 0, 0, 0, 0) == ACCEPTED  # MAVSDK's cancel
    assert texts(c) == ["[cal] calibration cancelled", "[cal] calibration failed: mag"]
    net.run(8.0)
    assert not texts(c)  # nothing more of it


def test_calibration_progress_lines_go_to_the_wire_but_not_the_console():
    sim, net, c = make()
    lines = []

    class Sink:
        def on_event(self, t, text):
            lines.append(text)

    sim.sinks.append(Sink())
    assert cmd(c, CAL, 1, 0, 0, 0, 0) == ACCEPTED
    net.run(2.5)
    assert len(texts(c)) == 23
    assert lines == ["[1] [cal] calibration started: 2 gyro", "[1] [cal] calibration done: gyro"]


# --- ArduCopter calibration ----------------------------------------------------------------------
def test_ardupilot_calibration_answers():
    _sim, _net, c = make("ardupilot", start_altitude_m=5)
    assert cmd(c, CAL, 1, 0, 0, 0, 0) == M.MAV_RESULT_FAILED  # armed
    assert texts(c) == ["Disarm to allow calibration"]
    _sim, _net, c = make("ardupilot")
    assert cmd(c, CAL, 1, 0, 0, 0, 0) == ACCEPTED  # gyro
    assert cmd(c, CAL, 0, 0, 1, 0, 0) == ACCEPTED  # baro
    assert texts(c) == ["Updating barometer calibration", "Barometer calibration complete"]
    assert cmd(c, CAL, 0, 0, 0, 0, 2) == ACCEPTED  # level trim
    assert cmd(c, CAL, 0, 1, 0, 0, 0) == M.MAV_RESULT_UNSUPPORTED  # compass: DO_START_MAG_CAL in ArduPilot
    assert cmd(c, CAL, 0, 0, 0, 0, 0) == M.MAV_RESULT_UNSUPPORTED


def positions(c) -> list[float]:
    return [m.param1 for m in c.take("COMMAND_LONG") if m.command == M.MAV_CMD_ACCELCAL_VEHICLE_POS]


def test_ardupilot_accel_calibration_asks_for_six_positions():
    _sim, net, c = make("ardupilot")
    assert cmd(c, CAL, 0, 0, 0, 0, 1) == ACCEPTED
    assert texts(c) == ["Place vehicle level and press any key."]
    net.run(2.05)
    assert positions(c) == [1, 1, 1]  # at once, then every second until confirmed
    c.send(M.MAVLink_command_ack_message(1, 1))  # MAVProxy's `accelcal`: ACK(position, result 1)
    net.run(0.6)
    assert texts(c) == ["Place vehicle on its LEFT side and press any key."]
    assert cmd(c, M.MAV_CMD_ACCELCAL_VEHICLE_POS, 5) == M.MAV_RESULT_FAILED  # not the one asked for
    for pos in range(2, 7):  # Mission Planner's way: the position by command (texts stop)
        assert cmd(c, M.MAV_CMD_ACCELCAL_VEHICLE_POS, pos) == ACCEPTED
        net.run(0.6)
    assert texts(c) == ["Calibration successful"]
    c.take()
    net.run(2.05)
    assert positions(c) == [M.ACCELCAL_VEHICLE_POS_SUCCESS] * 2  # reported every second from then on


# --- PARAM_SET of an unknown name --------------------------------------------------------------------
def test_unknown_param_set_px4_says_so_ardupilot_stays_silent():
    sim, _net, c = make()
    c.send(M.MAVLink_param_set_message(1, 1, b"NO_SUCH", 1.0, M.MAV_PARAM_TYPE_REAL32))
    assert texts(c) == ["[pm] unknown param: NO_SUCH"] and not c.take("PARAM_VALUE")
    c.send(M.MAVLink_param_set_message(1, 1, b"_HASH_CHECK", 0.0, M.MAV_PARAM_TYPE_UINT32))
    assert not texts(c) and not c.take("PARAM_VALUE")  # QGC's cache handshake
    assert sim.counters.params_rejected == 1
    sim, _net, c = make("ardupilot")
    c.send(M.MAVLink_param_set_message(1, 1, b"NO_SUCH", 1.0, M.MAV_PARAM_TYPE_REAL32))
    assert not texts(c) and not c.take("PARAM_VALUE")
    assert sim.counters.params_rejected == 1  # still counted in the reports


# --- consumed and dropped messages ---------------------------------------------------------------------
PLAY_TUNE_V2 = frame(400, bytes([1, 1, 0, 0, 0, 0]) + b"MFT200L16", 110)  # not in pymavlink's dialects


def test_fire_and_forget_messages_are_consumed_unimplemented_ones_counted_by_name():
    sim, net, c = make()
    c.send_bytes(PLAY_TUNE_V2)  # MAVSDK's tune plugin
    c.send(M.MAVLink_play_tune_message(1, 1, b"MFT200L16"))
    c.send(M.MAVLink_system_time_message(1_700_000_000_000_000, 0))
    c.send(M.MAVLink_gps_rtcm_data_message(0, 3, [0] * 180))
    for _ in range(3):
        c.send(M.MAVLink_set_gps_global_origin_message(1, 0, 0, 0))
    c.send(M.MAVLink_set_home_position_message(1, 0, 0, 0, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))
    c.send(M.MAVLink_debug_message(0, 1, 2.0))  # in no list
    net.run(1.0)
    assert sim.counters.dropped == {"SET_GPS_GLOBAL_ORIGIN": 3, "SET_HOME_POSITION": 1}
    assert sim.counters.unhandled == {"DEBUG": 1}
    assert not {k: n for k, n in sim.health.counts().items() if n}  # none of it is rejected input
    assert not texts(c, reports=True)


def test_request_data_stream_is_counted_as_not_implemented_for_ardupilot_only():
    for personality, dropped in (("px4", {}), ("ardupilot", {"REQUEST_DATA_STREAM": 1})):
        sim, _net, c = make(personality)
        c.send(M.MAVLink_request_data_stream_message(1, 1, 0, 4, 1))  # MAVProxy on connecting
        assert sim.counters.dropped == dropped and not sim.counters.unhandled


# --- capabilities --------------------------------------------------------------------------------------
def test_autopilot_version_and_sys_status_advertise_only_what_the_vehicle_does():
    _sim, net, c = make()
    assert cmd(c, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED
    caps = c.take("AUTOPILOT_VERSION")[0].capabilities
    for bit in ("MAVLINK2", "COMMAND_INT", "PARAM_FLOAT", "SET_ATTITUDE_TARGET",
                "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT", "PARAM_ENCODE_BYTEWISE",
                "MISSION_INT", "MISSION_FENCE", "MISSION_RALLY"):  # the mission protocol's lists
        assert caps & getattr(M, "MAV_PROTOCOL_CAPABILITY_" + bit), bit
    for bit in ("MISSION_FLOAT", "FTP", "TERRAIN",
                "FLIGHT_TERMINATION", "COMPASS_CALIBRATION"):
        assert not caps & getattr(M, "MAV_PROTOCOL_CAPABILITY_" + bit), bit
    net.run(1.01)
    st = c.take("SYS_STATUS")[-1]
    fence = M.MAV_SYS_STATUS_GEOFENCE
    assert not st.onboard_control_sensors_present & fence and not st.onboard_control_sensors_enabled & fence
    assert st.onboard_control_sensors_health & fence  # no fault: MAVProxy would say "fence breach"
    needed = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
              | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_PREARM_CHECK)  # MAVSDK's health
    assert st.onboard_control_sensors_present & needed == needed
    assert st.onboard_control_sensors_health & needed == needed


# --- dialects -----------------------------------------------------------------------------------------
def test_each_personality_parses_its_own_dialect():
    ekf = M.MAVLink_ekf_status_report_message(0, 0.1, 0.1, 0.1, 0.1, 0.1, 0)
    sim, net, c = make()  # px4: development, where EKF_STATUS_REPORT does not exist
    assert sim.links[1].dialect is development
    c.send(ekf)
    net.run(1.0)
    assert sim.links[1].stats.rx_unknown == 1 and sim.health.counts()["UNKNOWN_ID"] == 1
    assert sim.counters.handler_errors == 0 and not sim.counters.unhandled
    sim, net, c = make("ardupilot")
    assert sim.links[1].dialect is M
    c.send(ekf)
    assert sim.links[1].stats.rx_unknown == 0 and sim.counters.unhandled == {"EKF_STATUS_REPORT": 1}


def sent_ids(sim, net, c) -> set[int]:
    """Every message id the vehicle sends during a session that asks for everything it can answer."""
    ids: set[int] = set()
    for link in sim.links:
        link.on_bytes = lambda buf, way, t: ids.add(buf[7] | buf[8] << 8 | buf[9] << 16) if way == "tx" else None
    sim.announce()
    for msg_id in list(sim.telemetry[0].builders) + [M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN]:
        cmd(c, M.MAV_CMD_REQUEST_MESSAGE, msg_id)
    cmd(c, M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
    for p in ((1, 0, 0, 0, 0), (0, 0, 1, 0, 0), (0, 0, 0, 0, 1)):
        cmd(c, CAL, *p)
        net.run(8.0)
    c.send(M.MAVLink_param_request_list_message(1, 1))
    c.send(M.MAVLink_param_set_message(1, 1, b"NO_SUCH", 1.0, M.MAV_PARAM_TYPE_REAL32))
    c.send(M.MAVLink_mission_request_list_message(1, 1, 0))
    c.send(M.MAVLink_file_transfer_protocol_message(0, 1, 1, [0, 0, 0, 4] + [0] * 247))
    c.send(M.MAVLink_ping_message(1, 2, 0, 0))
    c.send(M.MAVLink_timesync_message(0, 1))
    c.send(M.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    c.send(M.MAVLink_set_attitude_target_message(0, 1, 1, 7, (1, 0, 0, 0), 0, 0, 0, 5.0))  # refused
    net.run(2.0)
    return ids


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_every_message_the_vehicle_sends_is_in_its_dialect(personality):
    ids = sent_ids(*make(personality))
    dialect = dialects.of(personality)
    assert len(ids) > 25  # the session did reach the replies
    assert {M.MAVLINK_MSG_ID_LOG_ENTRY, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, M.MAVLINK_MSG_ID_STATUSTEXT,
            M.MAVLINK_MSG_ID_NAMED_VALUE_INT} <= ids
    assert not {i for i in ids if i not in dialect.mavlink_map}
