"""Scenario timelines: every kind of entry changes the flight as it says, and contradictions are named."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadsitl.core.params import ConfigError
from quadsitl.scenario import definition, runner, timeline


def fly(*entries, duration=2.0, dt=0.01, **doc):
    """Run a scenario from the paper's hover at 5 m with these [[setpoint]] tables."""
    table = {"duration": duration, "dt": dt, "setpoint": list(entries), **doc}
    return runner.run(definition.from_table(table, name="test"))


def deg(result, col):
    return np.degrees(result.state[:, col])


def test_a_parameter_changes_the_response_after_its_time_and_not_before():
    base = fly({"t": 0.0, "roll_deg": -10.0})
    changed = fly({"t": 0.0, "roll_deg": -10.0}, {"t": 1.0, "ATT_ROLL_P": 0.4})
    k = 100  # t = 1 s: the controller reads the new gain at step 100, so state 101 is the first to move
    assert np.array_equal(base.state[: k + 1], changed.state[: k + 1])
    assert not np.array_equal(base.state[k + 1], changed.state[k + 1])
    # A stiffer roll loop gets closer to the −10° command by t = 2 s.
    assert abs(changed.state[-1, 6] - math.radians(-10)) < abs(base.state[-1, 6] - math.radians(-10))


def test_a_motor_delay_switched_on_in_flight_allocates_its_buffer():
    base = fly({"t": 0.0, "roll_deg": -10.0}, airframe="paper")
    delayed = fly({"t": 0.0, "roll_deg": -10.0}, {"t": 0.5, "SIM_MOT_DELAY": 0.03, "SIM_MOT_TAU": 0.02})
    assert np.array_equal(base.state[:51], delayed.state[:51])
    assert not np.allclose(base.state[60:], delayed.state[60:])
    assert delayed.status == "ok"


def test_position_target_is_reached_and_held_axes_stay_put():
    r = fly({"t": 1.0, "x": 2.0, "y": -1.0, "z": -7.0}, duration=25.0)
    assert np.allclose(r.state[:101, :3], [0.0, 0.0, -5.0], atol=1e-9)  # hover until t = 1 s
    assert np.allclose(r.state[-1, :3], [2.0, -1.0, -7.0], atol=0.05)
    assert np.allclose(r.state[-1, 3:6], 0.0, atol=0.02)


def test_x_alone_holds_y_where_the_vehicle_is_at_that_time():
    r = fly({"t": 0.5, "x": 1.0}, duration=25.0, initial={"velocity": [0.0, 1.0, 0.0]})
    y_then = r.state[50, 1]
    assert y_then == pytest.approx(0.5, abs=0.01)
    assert r.state[-1, 0] == pytest.approx(1.0, abs=0.05)
    assert r.state[-1, 1] == pytest.approx(y_then, abs=0.05)


def test_velocity_target_is_flown():
    r = fly({"t": 0.0, "vx": 1.0, "vz": -0.5}, duration=15.0)
    assert r.state[-1, 3] == pytest.approx(1.0, abs=0.02)
    assert r.state[-1, 5] == pytest.approx(-0.5, abs=0.02)
    assert r.state[-1, 0] > 10.0  # x grows about 1 m a second


def test_body_rates_integrate_into_the_attitude_reference():
    r = fly({"t": 0.0, "yaw_rate_dps": 20.0}, {"t": 1.0, "yaw_rate_dps": 0.0}, duration=6.0)
    psi_cmd = np.degrees(r.commands[:, 2])
    # Row k holds the reference tick k flew with: k + 1 ticks of 20 °/s · 0.01 s.
    assert psi_cmd[49] == pytest.approx(10.0, abs=1e-9)
    assert psi_cmd[99] == pytest.approx(20.0, abs=1e-9)
    assert psi_cmd[-1] == psi_cmd[99]  # held once the rate stops
    assert deg(r, 8)[-1] == pytest.approx(20.0, abs=0.5)
    r = fly({"t": 0.0, "roll_rate_dps": 10.0}, {"t": 0.5, "roll_rate_dps": 0.0}, duration=6.0)
    assert np.degrees(r.commands[-1, 0]) == pytest.approx(5.0, abs=1e-9)
    assert deg(r, 6)[-1] == pytest.approx(5.0, abs=0.3)


def test_an_angle_after_rates_stops_them():
    r = fly({"t": 0.0, "yaw_rate_dps": 20.0}, {"t": 1.0, "roll_deg": 3.0}, duration=3.0)
    psi_cmd = np.degrees(r.commands[:, 2])
    assert psi_cmd[-1] == pytest.approx(psi_cmd[100], abs=1e-9)
    assert np.degrees(r.commands[-1, 0]) == pytest.approx(3.0)


def test_collective_thrust_replaces_the_zdot_loop():
    hover = 1.25 * 9.81 / (4 * 6e-6 * 1000.0**2)
    r = fly({"t": 0.0, "thrust": hover}, duration=1.0)
    assert np.abs(r.state[:, 5]).max() < 1e-9  # exactly the weight: no vertical motion
    r = fly({"t": 0.0, "thrust": 0.6}, {"t": 1.0, "zdot": 0.0}, duration=4.0)
    assert np.all(r.inputs[:100, 0] == 0.6 * 24.0)
    assert r.state[100, 5] < -0.5  # climbing
    assert r.state[-1, 5] == pytest.approx(0.0, abs=0.05)  # the ż loop is back and holds


def test_metrics_window_ends_where_another_source_takes_the_channel():
    r = fly({"t": 0.0, "roll_deg": -10.0, "zdot": 1.0}, {"t": 1.0, "x": 0.0, "y": 0.0})
    roll = r.metrics["channels"]["roll"]
    assert roll["final"] == pytest.approx(math.degrees(r.state[100, 6]))
    assert r.metrics["channels"]["zdot"]["final"] == r.state[-1, 5]  # not taken over
    r = fly({"t": 0.0, "roll_deg": -10.0}, {"t": 0.5, "thrust": 0.5}, {"t": 1.0, "roll_deg": -5.0})
    assert set(r.metrics["channels"]) == {"roll"}
    assert r.metrics["channels"]["roll"]["command"] == pytest.approx(-5.0)
    assert r.metrics["channels"]["roll"]["t_peak_s"] >= 1.0


def test_the_paper_plan_is_its_step_commands():
    plan = timeline.plan(definition.paper().timeline, 0.01, 200)
    assert [(w.k0, w.k1, w.command) for w in plan.windows.values()] == [
        (0, 200, -10.0), (0, 200, 10.0), (0, 200, 10.0), (0, 200, 1.0)]


@pytest.mark.parametrize("entry,message", [
    ({"t": 0, "zdot": 1.0, "thrust": 0.5}, r"setpoint\[0\]\.thrust: cannot be combined with zdot"),
    ({"t": 0, "z": -3.0, "thrust": 0.5}, r"setpoint\[0\]\.thrust: cannot be combined with z"),
    ({"t": 0, "roll_deg": 5.0, "x": 1.0}, r"setpoint\[0\]\.x: cannot be combined with roll_deg"),
    ({"t": 0, "pitch_rate_dps": 5.0, "vy": 1.0}, r"setpoint\[0\]\.vy: cannot be combined"),
    ({"t": 0, "roll_deg": 5.0, "yaw_rate_dps": 5.0}, r"setpoint\[0\]\.yaw_rate_dps: cannot be combined "
                                                      "with roll_deg"),
    ({"t": 0, "yaw_deg": 5.0, "yaw_rate_dps": 5.0}, r"setpoint\[0\]\.yaw_rate_dps"),
    ({"t": 0, "thrust": 1.5}, r"setpoint\[0\]\.thrust: 1.5 is outside \[0, 1\]"),
    ({"t": 0, "ATT_ROLL_PP": 0.3}, r"setpoint\[0\]\.ATT_ROLL_PP: unknown parameter \(did you mean "
                                   "ATT_ROLL_P\\?\\)"),
    ({"t": 0, "att_roll_p": 0.3}, r"setpoint\[0\]\.att_roll_p: unknown key.*upper case: ATT_ROLL_P"),
    ({"t": 0, "rol_deg": 3.0}, r"setpoint\[0\]\.rol_deg: unknown key.*did you mean roll_deg"),
    ({"t": 0, "ATT_ROLL_P": -1.0}, r"setpoint\[0\]\.ATT_ROLL_P: -1.0 is out of range"),
    ({"t": 0, "MPC_LAND_SPEED": 1.0}, r"setpoint\[0\]\.MPC_LAND_SPEED: the autopilot's parameter"),
    ({"t": 0, "SIM_MOT_DELAY": 0.04}, r"setpoint\[0\]\.SIM_MOT_DELAY: .* at most 6 steps"),
    ({"t": 0, "SIM_TILT_GUARD": 20.0, "roll_deg": 25.0}, r"setpoint\[0\]\.roll_deg: 25.0° is beyond"),
])
def test_bad_entries_are_refused_naming_the_key(entry, message):
    with pytest.raises(ConfigError, match=message):
        definition.from_table({"dt": 0.005, "setpoint": [entry]}, name="bad")


def test_combinations_across_entries_are_allowed():
    # Each entry switches the axes it names; yaw keeps its own source beside a horizontal target.
    s = definition.from_table({"duration": 1.0, "setpoint": [
        {"t": 0.0, "thrust": 0.5, "roll_deg": 2.0}, {"t": 0.2, "x": 1.0, "yaw_rate_dps": 10.0},
        {"t": 0.4, "z": -6.0, "vz": -0.5, "yaw_deg": 0.0}, {"t": 0.6, "pitch_rate_dps": 3.0}]},
        name="ok")
    assert runner.run(s).status == "ok"
