"""Plans as tests: a mission file's `upload_mission` action uploads a QGroundControl .plan or a WPL
file as a ground station does, and expectations follow the mission's progress
(mission_reached, mission_item). Flown in deterministic mode (one process, virtual clock)."""

from __future__ import annotations

import json

import pytest

from quadsitl.core.params import ConfigError
from quadsitl.scripted import evaluate, plans, spec
from quadsitl.scripted.deterministic import fly_deterministic
from quadsitl.autopilot.telemetry import Home

HOME = Home()


def simple(jump_id, command, frame, params):
    return {"type": "SimpleItem", "autoContinue": True, "command": command, "doJumpId": jump_id,
            "frame": frame, "params": params}


def write_plan(path, items):
    path.write_text(json.dumps({"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
                                "mission": {"version": 2, "items": items,
                                            "plannedHomePosition": [HOME.lat_deg, HOME.lon_deg, HOME.alt_m]}}))
    return path


def square(path):
    """Takeoff to 8 m, two waypoints 25 m apart, land."""
    a, b = HOME.offset(25, 0), HOME.offset(25, 25)
    return write_plan(path, [simple(1, 22, 3, [0, 0, 0, None, HOME.lat_deg, HOME.lon_deg, 8]),
                             simple(2, 16, 3, [0, 0, 0, None, a.lat_deg, a.lon_deg, 8]),
                             simple(3, 16, 3, [0, 0, 0, None, b.lat_deg, b.lon_deg, 8]),
                             simple(4, 21, 3, [0, 0, 0, None, b.lat_deg, b.lon_deg, 0])])


def fly(tmp_path, text):
    path = tmp_path / "m.toml"
    path.write_text(text)
    run = fly_deterministic(spec.load(path))
    assert run.client.error is None, run.client.error
    return evaluate.judge_all(run.client)


PX4_MISSION = '''
name = "square"
timeout = 120.0
[[action]]
do = "arm"
[[action]]
do = "upload_mission"
file = "square.plan"
start = true
label = "fly"
[[expect]]
what = "mission_reached"
equals = {order}
after = "fly"
reaches_by = 110.0
[[expect]]
what = "landed"
equals = true
after = "fly"
by = 115.0
'''


def test_a_qgc_plan_flown_item_by_item_in_order(tmp_path):
    square(tmp_path / "square.plan")
    verdicts = fly(tmp_path, PX4_MISSION.format(order="[0, 1, 2, 3]"))
    assert [v.passed for v in verdicts] == [True, True], evaluate.table(verdicts)


def test_the_order_check_fails_on_another_order(tmp_path):
    square(tmp_path / "square.plan")
    verdicts = fly(tmp_path, PX4_MISSION.format(order="[0, 2, 1, 3]"))
    assert [v.passed for v in verdicts] == [False, True], evaluate.table(verdicts)


ARDUPILOT_MISSION = '''
personality = "ardupilot"
timeout = 150.0
[[action]]
do = "upload_mission"
file = "mission.txt"
[[action]]
do = "mode"
name = "GUIDED"
[[action]]
do = "arm"
[[action]]
do = "takeoff"
altitude = 10.0
[[action]]
do = "mode"
name = "AUTO"
label = "auto"
[[expect]]
what = "mission_reached"
equals = [1, 2, 3]
after = "auto"
reaches_by = 120.0
[[expect]]
what = "armed"
equals = false
after = "auto"
by = 140.0
'''


def test_a_wpl_file_in_the_ardupilot_personality(tmp_path):
    a, b = HOME.offset(30, 0), HOME.offset(30, 30)
    rows = [(0, 1, 0, 16, HOME.lat_deg, HOME.lon_deg, HOME.alt_m), (1, 0, 3, 22, 0, 0, 10),
            (2, 0, 3, 16, a.lat_deg, a.lon_deg, 10), (3, 0, 3, 16, b.lat_deg, b.lon_deg, 10),
            (4, 0, 3, 21, b.lat_deg, b.lon_deg, 0)]
    (tmp_path / "mission.txt").write_text("QGC WPL 110\n" + "".join(
        f"{i}\t{c}\t{f}\t{cmd}\t0\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t{alt}\t1\n" for i, c, f, cmd, lat, lon, alt in rows))
    verdicts = fly(tmp_path, ARDUPILOT_MISSION)
    assert [v.passed for v in verdicts] == [True, True], evaluate.table(verdicts)


def test_upload_items_as_qgc_does(tmp_path):
    path = write_plan(tmp_path / "p.plan", [simple(1, 16, 3, [0, 0, 0, None, 47.0, 8.0, 10]),
                                            simple(2, 16, 3, [0, 0, 0, None, 47.1, 8.0, 10]),
                                            simple(3, 177, 2, [2, 3, 0, 0, 0, 0, 0])])
    plan = plans.load_plan(path)
    px4 = plans.upload_items(plan, ardupilot=False)
    assert [i.command for i in px4] == [16, 16, 177] and px4[2].params[0] == 1  # doJumpId 2 is item 1
    ap = plans.upload_items(plan, ardupilot=True)
    assert [i.command for i in ap] == [16, 16, 16, 177] and ap[0].lat == HOME.lat_deg and ap[3].params[0] == 2
    assert plans.positional(px4[0]) and not plans.positional(px4[2])


def test_bad_plans_are_refused_with_the_file_and_the_reason(tmp_path):
    bad = tmp_path / "survey.plan"
    bad.write_text(json.dumps({"mission": {"items": [{"type": "ComplexItem", "complexItemType": "survey"}]}}))
    with pytest.raises(ConfigError, match=r"survey\.plan: mission\.items\[0\]: only SimpleItem"):
        plans.load_plan(bad)
    wpl = tmp_path / "w.txt"
    wpl.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\n")
    with pytest.raises(ConfigError, match=r"w\.txt:2: expected 12 fields"):
        plans.load_plan(wpl)
    m = tmp_path / "m.toml"
    m.write_text('[[action]]\ndo = "upload_mission"\nfile = "missing.plan"\n')
    with pytest.raises(ConfigError, match=r"m\.toml:3: action\[0\]\.file: .*/missing\.plan: cannot read"):
        spec.load(m)
