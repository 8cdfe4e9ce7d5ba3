"""The ground: no wind-up while resting on it, takeoffs that hold their target, the land detector,
auto-disarm, the hard-landing report and ArduCopter's crash check. In memory, real MAVLink bytes,
simulated time."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import kernel
from quadsitl.core import record as rec
from quadsitl.core.attitude import quat_from_euler
from quadsitl.core.fleet import Fleet
from quadsitl.core.params import Config
from tests.test_sitl_core import att_target, cmd, make, set_param

NAN = math.nan
ARM, TAKEOFF, LAND, REPOSITION, SET_MODE = 400, 22, 21, 192, 176


def texts(c) -> list[str]:
    return [m.text for m in c.take("STATUSTEXT")]


def run_until(net, cond, limit_s: float, step_s: float = 0.01) -> float:
    """Run simulated time until cond() holds; return the time it took (fails past limit_s)."""
    t0 = net.sim.t
    while not cond():
        assert net.sim.t - t0 < limit_s, f"condition not met within {limit_s} s"
        net.run(step_s)
    return net.sim.t - t0


def altitude(sim) -> float:
    return -float(sim.fleet.ws[0, rec.Z])


def takeoff(c, sim, alt: float) -> int:
    v = sim.vehicles[0]
    if v.p.name == "px4":
        return cmd(c, TAKEOFF, 0, 0, 0, NAN, NAN, NAN, sim.telemetry[0].home.alt_m + alt)
    return cmd(c, TAKEOFF, 0, 0, 0, NAN, NAN, NAN, alt)


def arm_and_take_off(personality: str, alt: float):
    sim, net, c = make(personality)
    if personality == "ardupilot":
        assert cmd(c, SET_MODE, 1, 4, 0) == 0  # GUIDED
    assert cmd(c, ARM, 1) == 0
    assert takeoff(c, sim, alt) == 0
    return sim, net, c


# --- no wind-up on the ground ----------------------------------------------------------------


def test_time_resting_on_the_ground_armed_leaves_the_controller_as_it_was():
    """A vehicle pressed onto the ground for 30 s (descent and a roll commanded) then climbs exactly
    as one that touched the ground for one tick: nothing was integrated against the ground."""
    fleet = Fleet(Config(), n=2)
    for i in range(2):
        fleet.reset(i, [0.0] * 12, armed=True)
        w = fleet.ws[i]
        w[rec.C_MODE] = 0
        w[rec.C_ZDOT] = 1.0  # down, into the ground
        w[rec.C_PHI] = math.radians(5)
        w[rec.C_PSI] = math.radians(20)
    kernel.advance(fleet.ws[0], fleet.aux[0], fleet.dt, kernel.EULER, 3000)  # 0 rests 30 s
    kernel.advance(fleet.ws[1], fleet.aux[1], fleet.dt, kernel.EULER, 1)  # 1 for one tick
    assert fleet.landed(0) and fleet.landed(1)
    for i in range(2):
        w = fleet.ws[i]
        w[rec.C_ZDOT] = -1.0
        w[rec.C_PHI] = 0.0
    out = fleet.record(300, list(range(12)))
    np.testing.assert_array_equal(out[:, 0, :], out[:, 1, :])
    assert out[-1, 0, rec.Z] < -1.0  # it did climb


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_climb_after_resting_armed_on_the_ground_is_not_wound_up(personality):
    """OFFBOARD/GUIDED_NOGPS attitude setpoints with climb-rate thrust: descend onto the ground, sit
    there armed for 30 s with descent still commanded, then command a 1 m/s climb: it climbs at
    1 m/s, as a vehicle that never sat there."""
    sim, net, c = make(personality, start_altitude_m=2)
    set_param(c, "ATT_THR_MODE", 1)
    set_param(c, "COM_DISARM_LAND" if personality == "px4" else "DISARM_DELAY", -1 if personality == "px4" else 0)
    down = att_target(thrust=0.25)  # ż = +1 m/s
    c.send(down)
    assert cmd(c, SET_MODE, *((129, 6, 0) if personality == "px4" else (1, 20, 0))) == 0
    for _ in range(int(35 / 0.1)):  # 2 s to the ground, then 33 s on it
        c.send(down)
        net.run(0.1)
    assert sim.vehicles[0].armed and sim.fleet.landed(0)
    up = att_target(thrust=0.75)  # ż = −1 m/s
    for _ in range(int(4 / 0.1)):
        c.send(up)
        net.run(0.1)
    assert -float(sim.fleet.ws[0, rec.VZ]) == pytest.approx(1.0, abs=0.05)


def test_takeoff_after_flying_into_the_ground_reaches_and_holds_its_target():
    """The first-hour case: a reposition to a point below the ground flies the vehicle into it;
    landing is detected and it disarms; re-armed, a 10 m takeoff completes and holds 10 m, and
    the landing after it descends at MPC_LAND_SPEED."""
    sim, net, c = arm_and_take_off("px4", 5.0)
    run_until(net, lambda: sim.vehicles[0].mode.name == "AUTO_LOITER", 20)
    home = sim.telemetry[0].home
    assert cmd(c, REPOSITION, -1, 0, 0, NAN, home.lat_deg, home.lon_deg, home.alt_m - 20) == 0
    run_until(net, lambda: not sim.vehicles[0].armed, 30)
    said = texts(c)
    assert "Landing detected" in said and "Landed: disarmed" in said
    assert cmd(c, ARM, 1) == 0
    assert takeoff(c, sim, 10.0) == 0
    run_until(net, lambda: sim.vehicles[0].mode.name == "AUTO_LOITER", 20)
    net.run(20.0)
    assert altitude(sim) == pytest.approx(10.0, abs=0.02)
    assert cmd(c, LAND, 0, 0, 0, NAN) == 0
    run_until(net, lambda: altitude(sim) < 4.0, 20)  # below MPC_LAND_ALT2 (5 m): MPC_LAND_SPEED
    assert float(sim.fleet.ws[0, rec.VZ]) == pytest.approx(0.7, abs=0.05)


# --- takeoff holds its target --------------------------------------------------------------


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
@pytest.mark.parametrize("target", [2.5, 10.0])
def test_takeoff_holds_the_target_within_2_cm(personality, target):
    sim, net, c = arm_and_take_off(personality, target)
    run_until(net, lambda: altitude(sim) >= 0.9 * target, 30)
    net.run(10.0)
    worst = 0.0
    for _ in range(100):  # the 10 s after that, every 0.1 s
        net.run(0.1)
        worst = max(worst, abs(altitude(sim) - target))
    assert worst <= 0.02, f"{personality}: {worst:.3f} m off a {target} m takeoff"


# --- the land detector and auto-disarm ---------------------------------------------------------


def test_px4_land_detected_then_disarmed_after_com_disarm_land():
    sim, net, c = arm_and_take_off("px4", 3.0)
    run_until(net, lambda: sim.vehicles[0].mode.name == "AUTO_LOITER", 20)
    set_param(c, "COM_DISARM_LAND", 4.0)
    c.take()
    assert cmd(c, LAND, 0, 0, 0, NAN) == 0
    run_until(net, lambda: sim.fleet.landed(0), 20)  # the physics touches down
    touch = sim.t
    assert not sim.vehicles[0].landed  # the detector needs LNDMC_TRIG_TIME
    detected = touch + run_until(net, lambda: sim.vehicles[0].landed, 3)
    assert detected - touch == pytest.approx(1.0, abs=0.05)
    assert c.last("EXTENDED_SYS_STATE") is not None
    net.run(3.9)
    assert sim.vehicles[0].armed
    net.run(0.15)
    assert not sim.vehicles[0].armed
    assert "Landed: disarmed" in texts(c)
    assert sim.vehicles[0].mode.name == "AUTO_LOITER"


def test_px4_armed_on_the_ground_disarms_after_com_disarm_prflt():
    sim, net, c = make("px4")
    assert cmd(c, ARM, 1) == 0
    net.run(9.9)
    assert sim.vehicles[0].armed
    net.run(0.2)
    assert not sim.vehicles[0].armed
    assert any("no takeoff within 10 s" in t for t in texts(c))


def test_ardupilot_land_disarms_at_touchdown_and_loiter_after_disarm_delay():
    sim, net, c = arm_and_take_off("ardupilot", 3.0)
    run_until(net, lambda: altitude(sim) > 2.95, 20)
    assert cmd(c, SET_MODE, 1, 9, 0) == 0  # LAND
    run_until(net, lambda: sim.vehicles[0].landed, 20)
    net.run(0.02)
    assert not sim.vehicles[0].armed and sim.vehicles[0].mode.name == "LAND"
    # In GUIDED pressed into the ground by a target below it, it is landed too, and DISARM_DELAY
    # (10 s) disarms it.
    sim, net, c = arm_and_take_off("ardupilot", 3.0)
    run_until(net, lambda: altitude(sim) > 2.95, 20)
    home = sim.telemetry[0].home
    assert cmd(c, REPOSITION, -1, 1, 0, NAN, home.lat_deg, home.lon_deg, home.alt_m - 20) == 0
    run_until(net, lambda: sim.vehicles[0].landed, 20)
    net.run(9.9)
    assert sim.vehicles[0].armed
    net.run(0.2)
    assert not sim.vehicles[0].armed


def test_hovering_just_above_the_ground_is_not_landed():
    """Hover thrust is not low: a vehicle holding 5 cm over the ground is flying."""
    sim, net, c = make("px4", start_altitude_m=0.05)
    net.run(5.0)
    assert sim.vehicles[0].armed and not sim.vehicles[0].landed
    assert c.last("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_IN_AIR


# --- touchdown report -----------------------------------------------------------------------


@pytest.mark.parametrize("thrust, hard", [(0.0, True), (0.4, False)])
def test_a_hard_touchdown_is_reported_with_its_speed(thrust, hard):
    """Climb-rate thrust 0 descends at ZVEL_MAX_DN = 2 m/s; 0.4 at 0.4 m/s."""
    sim, net, c = make("px4", start_altitude_m=3)
    set_param(c, "ATT_THR_MODE", 1)
    c.send(att_target(thrust=thrust))
    assert cmd(c, SET_MODE, 129, 6, 0) == 0
    said = []
    for _ in range(150):
        c.send(att_target(thrust=thrust))
        net.run(0.1)
        said += texts(c)
    assert sim.fleet.landed(0)
    hard_texts = [t for t in said if t.startswith("Hard landing")]
    if hard:
        assert len(hard_texts) == 1 and "at 2.0 m/s" in hard_texts[0] and "limit 1.5" in hard_texts[0]
    else:
        assert hard_texts == []


# --- ArduCopter's crash check ---------------------------------------------------------------


def _lean_against_target(personality: str):
    """Hover, lean 16° on an attitude target, freeze the roll control (gains 0), then command the
    opposite lean: 32° from target, leaning 16°, accelerating < 3 m/s²."""
    sim, net, c = make(personality, start_altitude_m=20)
    set_param(c, "ATT_THR_MODE", 1)
    lean = att_target(q=quat_from_euler(math.radians(16), 0, 0), thrust=0.5)
    c.send(lean)
    assert cmd(c, SET_MODE, *((129, 6, 0) if personality == "px4" else (1, 20, 0))) == 0
    for _ in range(40):
        c.send(lean)
        net.run(0.1)
    assert math.degrees(sim.fleet.ws[0, rec.PHI]) == pytest.approx(16, abs=0.5)
    for name in ("ATT_ROLL_P", "ATT_ROLL_I", "ATT_ROLL_D"):
        set_param(c, name, 0.0)
    away = att_target(q=quat_from_euler(math.radians(-16), 0, 0), thrust=0.5)
    c.take()
    return sim, net, c, away


def test_ardupilot_crash_check_disarms_after_2_s():
    sim, net, c, away = _lean_against_target("ardupilot")
    start = sim.t
    said = []
    while sim.vehicles[0].armed and sim.t - start < 5:
        c.send(away)
        net.run(0.05)
        said += texts(c)
    assert not sim.vehicles[0].armed
    assert 2.0 <= sim.t - start <= 2.3
    assert any(t.startswith("Crash: Disarming: AngErr=32>30") for t in said)


def test_px4_has_no_crash_check():
    sim, net, c, away = _lean_against_target("px4")
    for _ in range(60):
        c.send(away)
        net.run(0.05)
    assert sim.vehicles[0].armed
