"""A vehicle holding still in Hold, with nothing to watch but the clock, rests: its autopilot tick
is skipped until its next deadline (the GCS link's loss), until a message or an event wakes it,
or until its mode, arming, contact, thrust or configuration changes (Vehicle.update). Resting must
not change anything a client sees: the same flight with every tick woken (an empty event at every
tick, through the runner's public queue) sends the very same bytes."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.autopilot.runner import Callback, Runner
from quadsitl.autopilot.simulator import MANY_VEHICLES, SimOptions, Simulator
from quadsitl.core.params import paper
from quadsitl.mavlink.protocol import Link

PEER = ("127.0.0.1", 14550)
TICKS = 3000  # 30 s at 100 Hz: the GCS heard at 1 s, lost at 11 s, the return after COM_FAIL_ACT_T


def _flight(wake_every_tick: bool, gcs_heard_tick: int = 100, count: int = 1,
            land_second_at: int | None = None) -> tuple[bytes, list[str]]:
    """Every byte both links send, and the modes at each simulated second: vehicles hovering
    in Hold at 5 m (PX4, NAV_DLL_ACT 2: Return on data-link loss) hear one GCS heartbeat, then none;
    with land_second_at, vehicle 2 is told to land at that tick."""
    config = paper().replace_param("NAV_DLL_ACT", 2)
    sim = Simulator(SimOptions(start_altitude_m=5.0, config=config, count=count), [Link("gcs"), Link("api")])
    sent: list[bytes] = []
    runner = Runner(sim, [Callback(lambda d, a: sent.append(d)), Callback(lambda d, a: sent.append(d))])
    mav = M.MAVLink(None, 255, 190)
    for li in range(2):  # each link's peer: not a GCS (MAV_TYPE_ONBOARD_CONTROLLER)
        runner.receive(li, M.MAVLink_heartbeat_message(18, 8, 0, 0, 0, 3).pack(mav), PEER)
    if wake_every_tick:
        for k in range(TICKS):
            runner.at(k * sim.dt, lambda: None)
    modes = []
    for k in range(TICKS):
        if k == gcs_heard_tick:
            runner.receive(0, M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav), PEER)
        if k == land_second_at:
            land = M.MAVLink_command_long_message(2, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
            runner.receive(1, land.pack(mav), PEER)
        if k % 100 == 0:
            modes.append(sim.vehicles[0].mode.name if count == 1 else tuple(v.mode.name for v in sim.vehicles))
        runner.step()
    return b"".join(sent), modes


def test_a_resting_vehicle_sends_what_a_woken_one_sends_and_its_failsafe_fires_on_time():
    rested, modes = _flight(wake_every_tick=False)
    woken, woken_modes = _flight(wake_every_tick=True)
    assert modes[1:11] == ["AUTO_LOITER"] * 10  # holding still: where a vehicle rests
    assert "AUTO_RTL" in modes[12:]  # the data-link failsafe fired while it rested
    assert modes == woken_modes
    assert rested == woken


def test_the_comparison_sees_a_flight_that_differs_by_one_tick():
    rested, _ = _flight(wake_every_tick=False)
    later, _ = _flight(wake_every_tick=True, gcs_heard_tick=101)
    assert rested != later


def test_a_message_to_one_vehicle_leaves_the_other_resting_and_both_send_what_woken_ones_send():
    rested, modes = _flight(wake_every_tick=False, count=2, land_second_at=300)
    woken, woken_modes = _flight(wake_every_tick=True, count=2, land_second_at=300)
    assert modes[1:3] == [("AUTO_LOITER", "AUTO_LOITER")] * 2
    assert modes[3:11] == [("AUTO_LOITER", "AUTO_LAND")] * 8  # vehicle 1 holds (rests) while 2 lands
    assert modes == woken_modes
    assert rested == woken


def test_many_vehicles_rest_at_a_glance_and_send_what_woken_ones_send():
    """From MANY_VEHICLES on, the tick looks at the rests of all vehicles at once (Simulator.step)."""
    rested, modes = _flight(wake_every_tick=False, count=MANY_VEHICLES, land_second_at=300)
    woken, woken_modes = _flight(wake_every_tick=True, count=MANY_VEHICLES, land_second_at=300)
    assert [m[:2] for m in modes[3:11]] == [("AUTO_LOITER", "AUTO_LAND")] * 8
    assert "AUTO_RTL" in [m[0] for m in modes[12:]]  # the link failsafe fired on time, at rest
    assert modes == woken_modes
    assert rested == woken
