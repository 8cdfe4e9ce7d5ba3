"""Plan ids (opaque_id) in memory: MISSION_ACK of an upload, MISSION_COUNT of a download and
MISSION_CURRENT carry each list's id; it changes with the list and agrees between the messages
(px4: mission, fence and rally; ardupilot: the mission)."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from mission_helpers import item, upload, wp
from test_sitl_core import make
from quadsitl.mavlink.mission_ids import ids_of

FENCE, RALLY = M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY


def current_ids(c):
    c.take()
    c.net.run(1.1)  # MISSION_CURRENT streams at 1 Hz
    return ids_of(c.take("MISSION_CURRENT")[-1])


def count_id(c, mission_type=0):
    c.take()
    c.send(M.MAVLink_mission_request_list_message(1, 1, mission_type))
    count = c.take("MISSION_COUNT")[0]
    c.send(M.MAVLink_mission_ack_message(1, 1, 0, mission_type))
    return ids_of(count)[0]


def uploaded_id(c, items, mission_type=0):
    ack, _ = upload(c, items, mission_type)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    return ids_of(ack)[0]


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_mission_id_changes_with_the_mission_and_matches_ack_count_and_current(personality):
    sim, net, c = make(personality)
    assert current_ids(c)[0] == 0 and count_id(c) == 0  # no mission
    first = uploaded_id(c, [wp(sim, 0, 10, 0), wp(sim, 1, 20, 0)])
    assert first != 0
    assert current_ids(c)[0] == first and count_id(c) == first
    second = uploaded_id(c, [wp(sim, 0, 10, 0), wp(sim, 1, 20, 5)])  # one coordinate differs
    assert second not in (0, first)
    assert current_ids(c)[0] == second and count_id(c) == second
    assert uploaded_id(c, [wp(sim, 0, 10, 0), wp(sim, 1, 20, 0)]) == first  # the same plan, the same id
    c.send(M.MAVLink_mission_clear_all_message(1, 1, 0))
    assert ids_of(c.take("MISSION_ACK")[0])[0] == 0
    assert current_ids(c)[0] == 0


def test_px4_reports_fence_and_rally_ids_and_ardupilot_does_not():
    for personality, reported in (("px4", True), ("ardupilot", False)):
        sim, net, c = make(personality)
        fence = uploaded_id(c, [item(sim, 0, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, params=(50, 0, 0, 0),
                                     mission_type=FENCE)], FENCE)
        rally = uploaded_id(c, [item(sim, 0, M.MAV_CMD_NAV_RALLY_POINT, 30, 0, mission_type=RALLY)], RALLY)
        ids = current_ids(c)
        if reported:
            assert fence != 0 and rally != 0 and fence != rally
            assert ids[1:] == (fence, rally) and count_id(c, FENCE) == fence and count_id(c, RALLY) == rally
        else:
            assert (fence, rally) == (0, 0) and ids[1:] == (0, 0)
