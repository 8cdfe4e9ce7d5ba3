"""The small request/reply services every client probes: MAVLink FTP (answered "file not found" so
clients fall back to the parameter protocol at once), PING and TIMESYNC; MISSION_ACK for the
guided gotos (the mission protocol is mission_protocol.py)."""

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


def ping_reply(msg):
    """A PING addressed to everyone is answered; one addressed to us is a reply to a ping of ours."""
    if msg.target_system != 0:
        return None
    return M.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent())


def timesync_reply(msg, now_ns: int):
    if msg.tc1 != 0:
        return None
    return M.MAVLink_timesync_message(now_ns, msg.ts1)
