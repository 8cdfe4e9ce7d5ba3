"""The mission protocol in memory (real MAVLink bytes, a hand-driven clock): uploads, downloads,
clears, every error with its MAV_MISSION_RESULT, the timeouts and retries of each personality."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from mission_helpers import NAN, REL, do, download, fields, item, texts, upload, wp
from test_sitl_core import make

PERSONALITIES = ["px4", "ardupilot"]


def plan(sim):
    return [item(sim, 0, M.MAV_CMD_NAV_TAKEOFF, alt=10.0, current=1), wp(sim, 1, 30, 0),
            do(sim, 2, M.MAV_CMD_DO_CHANGE_SPEED, 1, 3.0, -1), wp(sim, 3, 30, 30, hold=2.0),
            item(sim, 4, M.MAV_CMD_NAV_LAND, 0, 30)]


@pytest.mark.parametrize("personality", PERSONALITIES)
def test_upload_then_download_gives_the_same_items(personality):
    sim, net, c = make(personality)
    items = plan(sim)
    ack, requests = upload(c, items)
    assert (ack.type, ack.mission_type, ack.target_system, ack.target_component) == (0, 0, 255, 190)
    assert [r.seq for r in requests] == [0, 1, 2, 3, 4]
    said = texts(c)
    got = download(c)
    first = 1 if personality == "ardupilot" else 0  # ArduPilot's item 0 is home
    assert [fields(m) for m in got[first:]] == [fields(m) for m in items[first:]]
    if personality == "ardupilot":
        home = sim.telemetry[0].home
        assert (got[0].command, got[0].x, got[0].y) == (16, round(home.lat_deg * 1e7), round(home.lon_deg * 1e7))
        assert "Flight plan received" in said


def test_px4_requests_switch_to_int_when_the_client_refuses_the_float_request():
    """PX4 starts with MISSION_REQUEST; MAVSDK answers it MAV_MISSION_UNSUPPORTED and PX4 asks again
    with MISSION_REQUEST_INT (MavlinkMissionManager::handle_mission_ack)."""
    sim, net, c = make("px4")
    items = plan(sim)

    def mavsdk(request):
        if request.get_type() == "MISSION_REQUEST":
            return M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_UNSUPPORTED, 0)
        return items[request.seq]

    ack, requests = upload(c, items, answer=mavsdk)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    assert [r.get_type() for r in requests[:2]] == ["MISSION_REQUEST", "MISSION_REQUEST_INT"]
    assert {r.get_type() for r in requests[2:]} == {"MISSION_REQUEST_INT"}


@pytest.mark.parametrize("personality", PERSONALITIES)
def test_legacy_mission_item_upload_and_download(personality):
    sim, net, c = make(personality)
    items = [wp(sim, 0, 0, 0, current=1, legacy=True), wp(sim, 1, 25, -10, alt=12.5, legacy=True)]
    assert upload(c, items)[0].type == 0
    got = download(c, legacy=True)
    assert got[1].get_type() == "MISSION_ITEM"
    assert got[1].x == pytest.approx(items[1].x, abs=1e-5)  # float32 degrees and got[1].z == 12.5


@pytest.mark.parametrize("frame,command,result", [
    (M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_NAV_WAYPOINT, M.MAV_MISSION_UNSUPPORTED_FRAME),
    (M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, M.MAV_MISSION_UNSUPPORTED_FRAME),
    (REL, M.MAV_CMD_NAV_LOITER_TURNS, M.MAV_MISSION_UNSUPPORTED),
    (M.MAV_FRAME_MISSION, M.MAV_CMD_CONDITION_YAW, M.MAV_MISSION_UNSUPPORTED),
    (M.MAV_FRAME_MISSION, M.MAV_CMD_NAV_WAYPOINT, M.MAV_MISSION_UNSUPPORTED),
    (REL, M.MAV_CMD_NAV_RALLY_POINT, M.MAV_MISSION_ERROR),
])
def test_px4_refuses_items_and_frames_it_does_not_support(frame, command, result):
    sim, net, c = make("px4")
    assert upload(c, [wp(sim, 0, 0, 0, current=1), wp(sim, 1, 10, 0)])[0].type == 0
    bad = item(sim, 1, command, 10, 0, frame=frame)
    ack, _ = upload(c, [wp(sim, 0, 0, 0, current=1), bad, wp(sim, 2, 20, 0)])
    assert ack.type == result
    assert any("refused" in t for t in texts(c))
    assert len(download(c)) == 2  # the mission stored before is kept
    assert sim.counters.mission_rejected == 1


@pytest.mark.parametrize("bad,result", [
    (dict(command=M.MAV_CMD_NAV_WAYPOINT, frame=M.MAV_FRAME_LOCAL_NED), M.MAV_MISSION_UNSUPPORTED_FRAME),
    (dict(command=M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION), M.MAV_MISSION_UNSUPPORTED),
    (dict(command=M.MAV_CMD_NAV_WAYPOINT, alt=NAN), M.MAV_MISSION_INVALID_PARAM7),
])
def test_ardupilot_refuses_what_ap_mission_cannot_store(bad, result):
    sim, net, c = make("ardupilot")
    assert upload(c, [wp(sim, 0, 0, 0, current=1), wp(sim, 1, 10, 0)])[0].type == 0  # a good one is taken
    ack, _ = upload(c, [wp(sim, 0, 0, 0, current=1), item(sim, 1, north=10, **bad)])
    assert ack.type == result


def test_ardupilot_accepts_what_px4_refuses():
    sim, net, c = make("ardupilot")
    items = [wp(sim, 0, 0, 0, current=1), item(sim, 1, M.MAV_CMD_NAV_LOITER_TURNS, 10, 0, params=(2, 0, 5, 0)),
             do(sim, 2, M.MAV_CMD_CONDITION_YAW, 90, 0, 1, 0),
             item(sim, 3, M.MAV_CMD_NAV_WAYPOINT, 10, 0, frame=M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)]
    assert upload(c, items)[0].type == M.MAV_MISSION_ACCEPTED


def test_ardupilot_jump_to_home_or_past_the_end_is_an_error():
    sim, net, c = make("ardupilot")
    for target in (0, 5):
        ack, _ = upload(c, [wp(sim, 0, 0, 0, current=1), wp(sim, 1, 10, 0), do(sim, 2, M.MAV_CMD_DO_JUMP, target, 1)])
        assert ack.type == M.MAV_MISSION_ERROR


@pytest.mark.parametrize("personality,limit", [("px4", 500), ("ardupilot", 700)])
def test_too_many_items_is_no_space(personality, limit):
    sim, net, c = make(personality)
    c.send(M.MAVLink_mission_count_message(1, 1, limit + 1, 0))
    ack = c.take("MISSION_ACK")
    assert ack[0].type == M.MAV_MISSION_NO_SPACE and c.take("MISSION_REQUEST", "MISSION_REQUEST_INT") == []


@pytest.mark.parametrize("personality,retry_s,timeout_s", [("px4", 0.25, 5.0), ("ardupilot", 1.0, 8.0)])
def test_a_silent_client_is_asked_again_then_the_upload_ends(personality, retry_s, timeout_s):
    sim, net, c = make(personality)
    c.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    assert len(c.take("MISSION_REQUEST", "MISSION_REQUEST_INT")) == 1
    net.run(timeout_s - 0.1)
    again = c.take("MISSION_REQUEST", "MISSION_REQUEST_INT")
    assert {r.seq for r in again} == {0}
    assert len(again) == pytest.approx((timeout_s - 0.1) / retry_s, abs=1.01)
    net.run(0.2)
    acks, said = c.take("MISSION_ACK"), texts(c)
    if personality == "px4":  # "Operation timeout", no ACK (MavlinkMissionManager::send)
        assert acks == [] and "Operation timeout" in said
    else:  # MissionItemProtocol::update
        assert [a.type for a in acks] == [M.MAV_MISSION_OPERATION_CANCELLED] and "Mission upload timeout" in said
    net.run(2.0)
    assert c.take("MISSION_REQUEST", "MISSION_REQUEST_INT") == []
    c.send(wp(sim, 0, 0, 0, current=1))
    assert c.take("MISSION_ACK")[0].type == M.MAV_MISSION_ERROR  # no upload in progress any more


def test_a_lost_item_is_requested_again_and_the_upload_completes():
    sim, net, c = make("px4")
    items = plan(sim)
    dropped = []

    def lossy(request):
        if request.seq == 2 and not dropped:
            dropped.append(request)
            return None  # lost on the way
        return items[request.seq]

    ack, requests = upload(c, items, answer=lossy)
    assert ack.type == 0 and [r.seq for r in requests].count(2) == 2


def test_item_out_of_sequence():
    """ArduPilot answers MAV_MISSION_INVALID_SEQUENCE and goes on; PX4 ignores the item."""
    for personality, answered in (("ardupilot", [M.MAV_MISSION_INVALID_SEQUENCE]), ("px4", [])):
        sim, net, c = make(personality)
        c.send(M.MAVLink_mission_count_message(1, 1, 2, 0))
        c.take()
        c.send(wp(sim, 1, 10, 0))
        assert [a.type for a in c.take("MISSION_ACK")] == answered
        c.send(wp(sim, 0, 0, 0, current=1))
        c.send(wp(sim, 1, 10, 0))
        assert c.take("MISSION_ACK")[-1].type == M.MAV_MISSION_ACCEPTED


@pytest.mark.parametrize("personality,result", [("px4", M.MAV_MISSION_ERROR), ("ardupilot", M.MAV_MISSION_DENIED)])
def test_a_second_client_cannot_upload_during_an_upload(personality, result):
    sim, net, c = make(personality)
    other = net.peer(1, port=50002, sysid=254)
    c.send(M.MAVLink_mission_count_message(1, 1, 2, 0))
    other.send(M.MAVLink_mission_count_message(1, 1, 1, 0))
    assert other.take("MISSION_ACK")[0].type == result


@pytest.mark.parametrize("personality", PERSONALITIES)
@pytest.mark.parametrize("mission_type,command", [(1, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION), (2, M.MAV_CMD_NAV_RALLY_POINT)])
def test_fence_and_rally_lists(personality, mission_type, command):
    sim, net, c = make(personality)
    points = [item(sim, k, command, 10 * k, 0, params=(50, 0, 0, 0), mission_type=mission_type) for k in range(3)]
    ack, requests = upload(c, points, mission_type=mission_type)
    assert (ack.type, ack.mission_type) == (0, mission_type)
    assert {r.mission_type for r in requests} == {mission_type}
    assert [fields(m) for m in download(c, mission_type)] == [fields(m) for m in points]
    assert len(download(c, 0)) == (1 if personality == "ardupilot" else 0)  # the mission is apart
    c.send(M.MAVLink_mission_clear_all_message(1, 1, mission_type))
    assert (lambda a: (a.type, a.mission_type))(c.take("MISSION_ACK")[0]) == (0, mission_type)
    assert download(c, mission_type) == []


@pytest.mark.parametrize("personality", PERSONALITIES)
def test_clear_all_empties_the_mission(personality):
    sim, net, c = make(personality)
    assert upload(c, plan(sim))[0].type == 0 and len(download(c)) == 5
    c.send(M.MAVLink_mission_clear_all_message(1, 1, 0))
    assert c.take("MISSION_ACK")[0].type == 0
    assert len(download(c)) == (1 if personality == "ardupilot" else 0)


def test_partial_upload_replaces_a_range_in_ardupilot_only():
    sim, net, c = make("ardupilot")
    items = plan(sim)
    upload(c, items)
    c.send(M.MAVLink_mission_write_partial_list_message(1, 1, 3, 3, 0))
    request = c.take("MISSION_REQUEST", "MISSION_REQUEST_INT")
    assert [r.seq for r in request] == [3]
    c.send(wp(sim, 3, 40, 40, alt=15.0))
    assert c.take("MISSION_ACK")[0].type == 0
    got = download(c)
    assert len(got) == 5 and got[3].z == 15.0 and fields(got[4]) == fields(items[4])
    c.send(M.MAVLink_mission_write_partial_list_message(1, 1, 4, 9, 0))
    assert c.take("MISSION_ACK")[0].type == M.MAV_MISSION_ERROR
    sim, net, c = make("px4")
    c.send(M.MAVLink_mission_write_partial_list_message(1, 1, 0, 0, 0))
    assert c.take("MISSION_ACK")[0].type == M.MAV_MISSION_UNSUPPORTED


def test_download_request_out_of_range_is_an_error():
    for personality in PERSONALITIES:
        sim, net, c = make(personality)
        upload(c, plan(sim))
        c.send(M.MAVLink_mission_request_list_message(1, 1, 0))
        c.take()
        c.send(M.MAVLink_mission_request_int_message(1, 1, 7, 0))
        assert c.take("MISSION_ACK")[0].type == M.MAV_MISSION_ERROR


def test_mission_current_is_streamed_and_set():
    sim, net, c = make("px4")
    upload(c, plan(sim))
    c.take()
    net.run(2.0)
    currents = c.take("MISSION_CURRENT")
    assert len(currents) == 2 and (currents[-1].seq, currents[-1].total) == (0, 5)
    assert currents[-1].mission_state == 2  # MISSION_STATE_NOT_STARTED
    c.send(M.MAVLink_mission_set_current_message(1, 1, 3))
    assert c.take("MISSION_CURRENT")[-1].seq == 3
    ack = None
    c.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MISSION_CURRENT, 0, 9, 0, 0, 0, 0, 0, 0))
    ack = c.take("COMMAND_ACK")[0]
    assert ack.result == M.MAV_RESULT_DENIED
    c.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MISSION_CURRENT, 0, 1, 0, 0, 0, 0, 0, 0))
    assert c.take("COMMAND_ACK")[0].result == 0 and c.take("MISSION_CURRENT")[-1].seq == 1


def test_missions_are_per_vehicle():
    sim, net, c = make("px4", count=2)
    upload(c, plan(sim))
    c.send(M.MAVLink_mission_request_list_message(2, 1, 0))
    assert c.take("MISSION_COUNT")[0].count == 0
    c.send(M.MAVLink_mission_request_list_message(1, 1, 0))
    assert c.take("MISSION_COUNT")[0].count == 5
