"""Missions flown in memory on simulated time: PX4 AUTO_MISSION and ArduCopter AUTO, item by item."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from mission_helpers import do, item, texts, upload, wp
from test_sitl_core import cmd, make, set_param
from quadsitl.core import record as rec

PX4_MISSION = (129, 4, 4)  # DO_SET_MODE params
AUTO = (1, 3)
GUIDED = (1, 4)


class Flight:
    """Runs the simulator, collecting MISSION_ITEM_REACHED (seq, t), STATUSTEXTs and positions."""

    def __init__(self, sim, net, c):
        self.sim, self.net, self.c = sim, net, c
        self.reached: list[tuple[int, float]] = []
        self.texts: list[str] = []
        self.track: list[tuple[float, float, float, float, float]] = []  # t, x, y, z, speed

    def run(self, seconds, until=None):
        for _ in range(round(seconds / 0.1)):
            self.net.run(0.1)
            self.reached += [(m.seq, self.sim.t) for m in self.c.take("MISSION_ITEM_REACHED")]
            self.texts += texts(self.c)
            w = self.sim.vehicles[0].row
            self.track.append((self.sim.t, float(w[rec.X]), float(w[rec.Y]), float(w[rec.Z]),
                               math.hypot(w[rec.VX], w[rec.VY])))
            if until is not None and until():
                return True
        return False

    @property
    def order(self):
        return [s for s, _ in self.reached]

    def when(self, seq):
        return next(t for s, t in self.reached if s == seq)

    @property
    def v(self):
        return self.sim.vehicles[0]

    def near(self, north, east, tol):
        w = self.v.row
        return math.hypot(w[rec.X] - north, w[rec.Y] - east) < tol


def px4_plan(sim):
    return [item(sim, 0, M.MAV_CMD_NAV_TAKEOFF, alt=10.0, current=1), wp(sim, 1, 40, 0),
            wp(sim, 2, 40, 40, hold=3.0), item(sim, 3, M.MAV_CMD_NAV_LAND, 0, 40)]


def test_px4_flies_the_mission_in_order_and_lands():
    sim, net, c = make("px4")
    assert upload(c, px4_plan(sim))[0].type == 0
    f = Flight(sim, net, c)
    assert cmd(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, *PX4_MISSION) == 0
    assert f.run(90, until=lambda: not f.v.armed)
    assert f.order == [0, 1, 2, 3]
    assert f.when(0) < 12  # 10 m at MPC_TKO_SPEED-ish
    assert f.when(2) - f.when(1) > 3.0  # the hold time at item 2
    assert f.near(0, 40, 1.0) and f.v.landed
    assert "Landed: disarmed" in f.texts
    assert f.v.mode.name == "AUTO_MISSION"
    # the cruise speed is MPC_XY_CRUISE (5 m/s, capped by MPC_XY_VEL_MAX)
    assert max(s for *_, s in f.track) == pytest.approx(5.0, abs=0.4)


def test_px4_cruise_speed_follows_mpc_xy_cruise_and_do_change_speed():
    sim, net, c = make("px4")
    set_param(c, "MPC_XY_CRUISE", 3.0)
    items = [item(sim, 0, M.MAV_CMD_NAV_TAKEOFF, alt=5.0, current=1), wp(sim, 1, 60, 0, alt=5.0),
             do(sim, 2, M.MAV_CMD_DO_CHANGE_SPEED, 1, 1.5, -1), wp(sim, 3, 60, 40, alt=5.0)]
    upload(c, items)
    f = Flight(sim, net, c)
    cmd(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    cmd(c, M.MAV_CMD_DO_SET_MODE, *PX4_MISSION)
    assert f.run(120, until=lambda: 3 in f.order)
    first_leg = [s for t, *_, s in f.track if f.when(0) + 5 < t < f.when(1)]
    second_leg = [s for t, *_, s in f.track if f.when(2) + 8 < t < f.when(3) - 8]
    assert max(first_leg) == pytest.approx(3.0, abs=0.3)
    assert max(second_leg) == pytest.approx(1.5, abs=0.2)


def test_px4_takes_off_first_when_started_on_the_ground_without_a_takeoff_item():
    sim, net, c = make("px4")
    upload(c, [wp(sim, 0, 20, 0, alt=8.0, current=1)])
    f = Flight(sim, net, c)
    cmd(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    cmd(c, M.MAV_CMD_DO_SET_MODE, *PX4_MISSION)
    f.run(1.5)
    assert f.near(0, 0, 0.1) and f.v.row[rec.Z] < -1.5  # straight up first (MIS_TAKEOFF_ALT)
    assert f.run(40, until=lambda: 0 in f.order)
    f.run(1)
    assert "Mission finished" in f.texts
    assert f.v.row[rec.Z] == pytest.approx(-8.0, abs=0.8)


def test_px4_hold_pauses_and_mission_resumes_towards_the_same_item():
    sim, net, c = make("px4", start_altitude_m=10)
    upload(c, [wp(sim, 0, 0, 0, current=1), wp(sim, 1, 80, 0)])
    f = Flight(sim, net, c)
    cmd(c, M.MAV_CMD_DO_SET_MODE, *PX4_MISSION)
    f.run(8)
    assert f.order == [0] and 10 < f.v.row[rec.X] < 60
    cmd(c, M.MAV_CMD_DO_SET_MODE, 129, 4, 3)  # Hold (MAVSDK pause_mission)
    f.run(10)
    paused_at = float(f.v.row[rec.X])
    f.run(3)
    assert abs(f.v.row[rec.X] - paused_at) < 0.3 and 1 not in f.order
    c.take()
    c.net.run(1.0)
    assert c.take("MISSION_CURRENT")[-1].mission_state == 4  # MISSION_STATE_PAUSED
    cmd(c, M.MAV_CMD_DO_SET_MODE, *PX4_MISSION)
    assert f.run(40, until=lambda: 1 in f.order)
    assert f.order == [0, 1]


def test_px4_mission_mode_without_a_mission_is_rejected():
    sim, net, c = make("px4", start_altitude_m=5)
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, *PX4_MISSION) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert any("no mission" in t for t in texts(c))
    assert cmd(c, M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_DENIED


def test_px4_mission_start_arms_and_flies():
    sim, net, c = make("px4")
    upload(c, px4_plan(sim))
    f = Flight(sim, net, c)
    assert cmd(c, M.MAV_CMD_MISSION_START, 0, 0) == 0
    assert f.v.armed and f.v.mode.name == "AUTO_MISSION"
    assert f.run(30, until=lambda: 1 in f.order)


@pytest.mark.parametrize("personality,mode", [("px4", PX4_MISSION), ("ardupilot", AUTO)])
def test_do_jump_repeats_the_loop_its_count_of_times(personality, mode):
    sim, net, c = make(personality, start_altitude_m=10)
    first = 1 if personality == "ardupilot" else 0
    items = [wp(sim, 0, 0, 0, current=1)] if first else []
    base = len(items)
    items += [wp(sim, base, 30, 0), wp(sim, base + 1, 30, 30), do(sim, base + 2, M.MAV_CMD_DO_JUMP, base, 2),
              wp(sim, base + 3, 0, 0)]
    items[0] = wp(sim, 0, *((0, 0) if first else (30, 0)), current=1)
    upload(c, items)
    f = Flight(sim, net, c)
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, *mode) == 0
    assert f.run(200, until=lambda: base + 3 in f.order)
    assert f.order == [base, base + 1] * 3 + [base + 3]


def test_ardupilot_auto_needs_a_takeoff_first_when_armed_on_the_ground():
    sim, net, c = make("ardupilot")
    upload(c, [wp(sim, 0, 0, 0, current=1), wp(sim, 1, 20, 0)])
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, *GUIDED) == 0
    assert cmd(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, *AUTO) == M.MAV_RESULT_FAILED
    assert any("Auto: Missing Takeoff Cmd" in t for t in texts(c))


def test_ardupilot_auto_on_the_ground_waits_for_mission_start_then_flies_and_lands():
    sim, net, c = make("ardupilot")
    items = [wp(sim, 0, 0, 0, current=1), item(sim, 1, M.MAV_CMD_NAV_TAKEOFF, alt=10.0),
             wp(sim, 2, 30, 0, hold=2.0), item(sim, 3, M.MAV_CMD_NAV_LAND, 30, 0)]
    upload(c, items)
    f = Flight(sim, net, c)
    cmd(c, M.MAV_CMD_DO_SET_MODE, *GUIDED)
    cmd(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert cmd(c, M.MAV_CMD_DO_SET_MODE, *AUTO) == 0
    f.run(3)
    assert f.v.landed and any("waiting for MISSION_START" in t for t in f.texts)
    assert cmd(c, M.MAV_CMD_MISSION_START, 0, 0) == 0
    assert f.run(90, until=lambda: not f.v.armed)
    assert f.order == [1, 2]  # ArduCopter stays on NAV_LAND and disarms at touchdown (verify_land)
    assert f.near(30, 0, 2.0) and any("Reached command #2" in t for t in f.texts)
    # WPNAV_SPEED 1000 cm/s
    assert max(s for *_, s in f.track) == pytest.approx(10.0, abs=0.5)


def test_arducopter_runs_do_items_beside_the_nav_item_before_them():
    """A DO_CHANGE_SPEED after waypoint 1 already slows the leg to waypoint 1 (AP_Mission: the DO
    items after a NAV item run while it is flown); in PX4 it would slow the next leg."""
    sim, net, c = make("ardupilot", start_altitude_m=5)
    items = [wp(sim, 0, 0, 0, current=1), wp(sim, 1, 60, 0, alt=5.0), do(sim, 2, M.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0),
             wp(sim, 3, 60, 30, alt=5.0)]
    upload(c, items)
    f = Flight(sim, net, c)
    cmd(c, M.MAV_CMD_DO_SET_MODE, *AUTO)
    assert f.run(120, until=lambda: 3 in f.order)
    assert f.order == [2, 1, 3]
    assert max(s for *_, s in f.track) == pytest.approx(2.0, abs=0.3)


def test_arducopter_condition_yaw_and_loiter_turns():
    sim, net, c = make("ardupilot", start_altitude_m=10)
    items = [wp(sim, 0, 0, 0, current=1), wp(sim, 1, 0, 0, hold=8.0), do(sim, 2, M.MAV_CMD_CONDITION_YAW, 90, 0, 1, 0),
             item(sim, 3, M.MAV_CMD_NAV_LOITER_TURNS, 0, 0, params=(1, 0, 8, 0))]
    upload(c, items)
    f = Flight(sim, net, c)
    cmd(c, M.MAV_CMD_DO_SET_MODE, *AUTO)
    assert f.run(10, until=lambda: 2 in f.order)
    assert math.degrees(f.v.row[rec.PSI]) == pytest.approx(90, abs=10)  # met within 2 deg, then settles
    assert f.run(60, until=lambda: 3 in f.order)
    radii = [math.hypot(x, y) for t, x, y, *_ in f.track if t > f.when(1) + 8]
    assert sorted(radii)[len(radii) // 2] == pytest.approx(8.0, abs=CIRCLE_TOLERANCE_M)


CIRCLE_TOLERANCE_M = 0.6  # NAV_LOITER_TURNS once on the circle (stated in docs/sitl.md)


def test_arducopter_loiter_turns_flies_the_items_radius():
    """Once on the circle (its last 10 s), the vehicle stays within the tolerance of param 3; the
    target's centripetal acceleration fed forward is what keeps the paper's slow loop from flying
    it wide."""
    sim, net, c = make("ardupilot", start_altitude_m=10)
    upload(c, [wp(sim, 0, 0, 0, current=1), item(sim, 1, M.MAV_CMD_NAV_LOITER_TURNS, 0, 0, params=(1.5, 0, 8, 0))])
    f = Flight(sim, net, c)
    cmd(c, M.MAV_CMD_DO_SET_MODE, *AUTO)
    assert f.run(45, until=lambda: 1 in f.order)
    radii = [math.hypot(x, y) for t, x, y, *_ in f.track if t > f.when(1) - 10]
    assert max(abs(r - 8.0) for r in radii) < CIRCLE_TOLERANCE_M, (min(radii), max(radii))


def test_arducopter_mis_restart_decides_where_auto_starts_again():
    for restart, expected_first in ((0, 2), (1, 1)):
        sim, net, c = make("ardupilot", start_altitude_m=10)
        upload(c, [wp(sim, 0, 0, 0, current=1), wp(sim, 1, 10, 0), wp(sim, 2, 10, 30), wp(sim, 3, 0, 0)])
        set_param(c, "MIS_RESTART", restart)
        f = Flight(sim, net, c)
        cmd(c, M.MAV_CMD_DO_SET_MODE, *AUTO)
        assert f.run(40, until=lambda: 1 in f.order)
        f.run(2)
        cmd(c, M.MAV_CMD_DO_SET_MODE, 1, 5)  # LOITER
        f.run(2)
        f.reached.clear()
        cmd(c, M.MAV_CMD_DO_SET_MODE, *AUTO)
        assert f.run(60, until=lambda: f.order != [])
        assert f.order[0] == expected_first


@pytest.mark.parametrize("personality,mode", [("px4", PX4_MISSION), ("ardupilot", AUTO)])
def test_return_to_launch_item_lands_at_home(personality, mode):
    sim, net, c = make(personality, start_altitude_m=10)
    if personality == "px4":  # PX4's 60 m return altitude would make the flight long, not different
        set_param(c, "RTL_RETURN_ALT", 15.0)
    items = [wp(sim, 0, 0, 0, current=1)] if personality == "ardupilot" else []
    items += [wp(sim, len(items), 30, 10), item(sim, len(items) + 1, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, frame=M.MAV_FRAME_MISSION)]
    items[0] = wp(sim, 0, *((0, 0) if personality == "ardupilot" else (30, 10)), current=1)
    upload(c, items)
    f = Flight(sim, net, c)
    cmd(c, M.MAV_CMD_DO_SET_MODE, *mode)
    assert f.run(120, until=lambda: not f.v.armed)
    assert f.near(0, 0, 1.0)


def test_end_of_mission_in_the_air_holds_there():
    for personality, mode in (("px4", PX4_MISSION), ("ardupilot", AUTO)):
        sim, net, c = make(personality, start_altitude_m=10)
        upload(c, [wp(sim, 0, 0, 0, current=1), wp(sim, 1, 20, 0)])
        f = Flight(sim, net, c)
        cmd(c, M.MAV_CMD_DO_SET_MODE, *mode)
        assert f.run(40, until=lambda: 1 in f.order)
        f.run(15)
        assert f.near(20, 0, 1.0) and f.v.armed and f.track[-1][4] < 0.1
        c.take()
        net.run(1.0)
        assert c.take("MISSION_CURRENT")[-1].mission_state == 5  # MISSION_STATE_COMPLETE


def test_a_mission_is_reset_by_disarming():
    sim, net, c = make("px4")
    upload(c, px4_plan(sim))
    f = Flight(sim, net, c)
    cmd(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    cmd(c, M.MAV_CMD_DO_SET_MODE, *PX4_MISSION)
    assert f.run(120, until=lambda: not f.v.armed)
    c.take()
    net.run(1.0)
    last = c.take("MISSION_CURRENT")[-1]
    assert (last.seq, last.mission_state) == (0, 2)
    f.reached.clear()
    assert cmd(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0  # armed again in AUTO_MISSION: flown again
    assert f.run(30, until=lambda: 1 in f.order) and f.order == [0, 1]
