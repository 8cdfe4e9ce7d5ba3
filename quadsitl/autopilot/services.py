"""The small request/reply services every client probes: MAVLink FTP (answered "file not found" so
clients fall back to the parameter protocol at once), the log protocol (no logs stored), PING and
TIMESYNC; MISSION_ACK for the guided gotos (the mission protocol is mission_protocol.py); and what
is done with the messages that have no handler (`CONSUMED`, `NOT_IMPLEMENTED`)."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

M = mavlink

# MAVLink FTP (https://mavlink.io/en/services/ftp.html)
FTP_TERMINATE_SESSION, FTP_RESET_SESSIONS, FTP_OPEN_FILE_RO = 1, 2, 4
FTP_ACK, FTP_NAK = 128, 129
FTP_ERR_UNKNOWN_COMMAND, FTP_ERR_FILE_NOT_FOUND = 7, 10
_FTP_FILE_OPS = {3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15}  # list/open/read/... a path


def ftp_reply(msg):
    """The FILE_TRANSFER_PROTOCOL answer to one request: ACK for session housekeeping, NAK
    FileNotFound for anything touching a file (there is no file system), NAK UnknownCommand else."""
    req = bytes(msg.payload)
    seq = int.from_bytes(req[0:2], "little")
    session, opcode = req[2], req[3]
    out = bytearray(251)
    out[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
    out[2] = session
    out[5] = opcode  # req_opcode
    if opcode in (FTP_TERMINATE_SESSION, FTP_RESET_SESSIONS):
        out[3] = FTP_ACK
    else:
        out[3] = FTP_NAK
        out[4] = 1  # size
        out[12] = FTP_ERR_FILE_NOT_FOUND if opcode in _FTP_FILE_OPS else FTP_ERR_UNKNOWN_COMMAND
    return M.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(), list(out))


def mission_ack(msg, result: int):
    """The MISSION_ACK answering msg (same mission_type), to its sender."""
    return M.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(), result,
                                         getattr(msg, "mission_type", 0))


def log_entry_reply(msg):
    """LOG_REQUEST_LIST with no logs stored: one LOG_ENTRY with id 0 and num_logs 0, as the MAVLink
    log protocol asks and as PX4 (mavlink_log_handler.cpp) and ArduPilot (AP_Logger_MAVLinkLogTransfer.cpp,
    handle_log_send_listing) answer when there are none."""
    return M.MAVLink_log_entry_message(0, 0, 0, 0, 0)


# Messages that need no answer and ask for nothing the simulator lacks: taken in silence.
CONSUMED = frozenset({
    "HEARTBEAT",  # a client's own (it says nothing the vehicle acts on)
    "COMMAND_ACK", "MISSION_ACK",  # acknowledgements of what the vehicle sent
    "RADIO_STATUS",  # a telemetry radio's link report
    "SYSTEM_TIME",  # a GCS's clock: the vehicle keeps simulated time
    "PLAY_TUNE", "PLAY_TUNE_V2",  # there is no buzzer
    "GPS_INJECT_DATA", "GPS_RTCM_DATA",  # RTK corrections: the simulated position is exact already
    "LOG_REQUEST_DATA", "LOG_ERASE", "LOG_REQUEST_END",  # no logs: nothing to send or erase
    "REQUEST_DATA_STREAM",  # the old stream request, ignored as PX4 does (rates: SET_MESSAGE_INTERVAL)
    "STATUSTEXT", "NAMED_VALUE_FLOAT", "NAMED_VALUE_INT",  # other components' reports
})

# Messages that ask for something the simulator does not do (yet): dropped on purpose and counted
# by name in the exit report, so a client that relies on one can be seen to.
NOT_IMPLEMENTED = frozenset({
    "LANDING_TARGET",  # precision landing
    "SET_ACTUATOR_CONTROL_TARGET", "SET_HOME_POSITION", "SET_GPS_GLOBAL_ORIGIN",
    "VISION_POSITION_ESTIMATE", "VISION_SPEED_ESTIMATE", "ODOMETRY", "ATT_POS_MOCAP",  # external navigation
    "DISTANCE_SENSOR", "OBSTACLE_DISTANCE", "OPTICAL_FLOW", "ADSB_VEHICLE", "FOLLOW_TARGET",
    "GIMBAL_MANAGER_SET_ATTITUDE", "GIMBAL_MANAGER_SET_PITCHYAW", "TERRAIN_DATA", "TERRAIN_CHECK",
})


def ignored(personality: str) -> tuple[frozenset[str], frozenset[str]]:
    """(consumed, not implemented) for a personality. ArduCopter sets its stream rates from
    REQUEST_DATA_STREAM (MAVProxy sends it on connecting), which quadsitl does not, so with the
    ardupilot personality it is counted as not implemented."""
    if personality == "ardupilot":
        return CONSUMED - {"REQUEST_DATA_STREAM"}, NOT_IMPLEMENTED | {"REQUEST_DATA_STREAM"}
    return CONSUMED, NOT_IMPLEMENTED


def ping_reply(msg):
    """A PING addressed to everyone is answered; one addressed to us is a reply to a ping of ours."""
    if msg.target_system != 0:
        return None
    return M.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent())


def timesync_reply(msg, now_ns: int):
    if msg.tc1 != 0:
        return None
    return M.MAVLink_timesync_message(now_ns, msg.ts1)
