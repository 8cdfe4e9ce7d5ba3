"""The battery and motor failures (docs/environment.md): physics against the energy the rotors'
power draws, the autopilots' battery failsafes, and a motor that fails without the mixer knowing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec
from quadsitl.core.fleet import Fleet
from quadsitl.core.params import paper, realistic
from quadsitl.model import battery
from tests.test_sitl_core import cmd, make, set_param

G = 9.81
HOVER = [0, 0, -20, 0, 0, 0, 0, 0, 0, 0, 0, 0]


def hover_power(config):
    """The electrical power of a level hover: 4·kQ·Ω_h³ / η, Ω_h = √(m·g / 4kT)."""
    p = config.plant
    omega = math.sqrt(p.mass_kg * G / (4 * p.kt))
    return 4 * p.kq * omega**3 / config.battery.efficiency


def pack_energy_j(config):
    """The pack's energy at its open-circuit voltage: capacity · n · ∫₀¹ OCV(s) ds."""
    s = np.linspace(0.0, 1.0, 20001)
    ocv = np.interp(s, battery.SOC_TABLE, battery.OCV_TABLE)
    return config.battery.capacity_ah * 3600 * config.battery.cells * np.trapezoid(ocv, s)


def hovering(config, seconds):
    f = Fleet(config, dt=0.01, integrator="rk4")
    f.reset(0, HOVER, armed=True)
    out = f.record(round(seconds / 0.01), [rec.column("BAT_USED"), rec.column("BAT_V"),
                                            rec.column("BAT_I"), rec.Z])[:, 0]
    return f, out


def test_hover_endurance_and_voltage_are_the_rotors_energy():
    """Hovering the 4S 5 Ah pack flat: the time to use its charge is its energy over the hover's
    electrical power (±5 %: the internal resistance's loss, ~2 %, is the difference), and at half
    charge the voltage is n·OCV(½) − I·R with I·V the hover's power (±1 %)."""
    c = realistic()
    p = hover_power(c)
    f, out = hovering(c, 1500.0)
    used, volts = out[:, 0], out[:, 1]
    cap = c.battery.capacity_ah * 3600
    t_empty = np.argmax(used >= cap) * 0.01
    assert t_empty == pytest.approx(pack_energy_j(c) / p, rel=0.05)
    assert abs(out[-1, 3] + 20) < 0.5  # still hovering at the end (the sag leaves it enough thrust)
    half = np.argmax(used >= cap / 2)
    e = c.battery.cells * battery.cell_ocv(0.5)
    i = battery.current(e, c.battery.resistance_ohm, p)
    assert volts[half] == pytest.approx(e - i * c.battery.resistance_ohm, rel=0.01)
    # the checker tells the efficiency apart: at η = 1 the pack would last 1/0.7 as long
    assert abs(t_empty - pack_energy_j(c) / (p * c.battery.efficiency)) > 0.2 * t_empty


def test_voltage_sag_limits_the_top_thrust():
    """At full thrust the rotors top out at Ω_max·V/V_full: the thrust is T_max·(V/V_full)² (±1 %)
    of the last tick's voltage, which sags under the full-power current."""
    c = realistic()
    f = Fleet(c, dt=0.01, integrator="rk4")
    f.reset(0, HOVER, armed=True)
    w = f.ws[0]
    w[rec.C_MODE] = rec.MODE_COLLECTIVE
    w[rec.C_THRUST] = c.plant.thrust_max_n
    f.step(100)
    v = f.aux[0, rec.BAT_V]
    full = c.battery.cells * battery.CELL_FULL_V
    assert v < 0.97 * full
    assert w[rec.U_T] == pytest.approx(c.plant.thrust_max_n * (v / full) ** 2, rel=0.01)


def test_no_battery_model_reports_the_ideal_supply():
    sim, net, c = make()
    net.run(1.05)
    s = c.take("SYS_STATUS")[-1]
    assert s.voltage_battery == 16200 and s.battery_remaining == 100


def test_battery_status_reports_the_pack():
    """SYS_STATUS and BATTERY_STATUS: voltage, current, consumed, remaining, time remaining, from
    the battery model's state."""
    sim, net, c = make(config=realistic(), start_altitude_m=10, integrator="rk4")
    net.run(60.0)
    c.take()
    net.run(1.0)
    s, b = c.take("SYS_STATUS")[-1], c.take("BATTERY_STATUS")[-1]
    aux = sim.fleet.aux[0]
    assert s.voltage_battery == pytest.approx(aux[rec.BAT_V] * 1e3, abs=20)
    assert s.current_battery == pytest.approx(aux[rec.BAT_I] * 100, abs=10)
    used_mah = aux[rec.BAT_USED] / 3.6
    assert b.current_consumed == pytest.approx(used_mah, abs=2)
    assert b.battery_remaining == round(100 * (1 - used_mah / 5000))
    assert b.time_remaining == pytest.approx((5000 - used_mah) * 3.6 / aux[rec.BAT_I], rel=0.02)
    assert 14.0 < s.voltage_battery / 1e3 < 16.8 and 10.0 < aux[rec.BAT_I] < 20.0


def _flight_log(c, net, sim, seconds):
    modes, texts = [], []
    for _ in range(int(seconds)):
        net.run(1.0)
        texts += [m.text for m in c.take("STATUSTEXT")]
        modes.append(sim.vehicles[0].mode.name)
    return modes, texts


def test_px4_battery_failsafe_returns_at_critical_and_lands_at_emergency():
    """COM_LOW_BAT_ACT 3 on a 0.25 Ah pack: a low warning, then RTL at critical, Land at emergency."""
    sim, net, c = make(config=realistic(), start_altitude_m=10, integrator="rk4")
    set_param(c, "COM_LOW_BAT_ACT", 3, M.MAV_PARAM_TYPE_INT32)
    set_param(c, "SIM_BATT_CAP_AH", 0.25)
    modes, texts = _flight_log(c, net, sim, 90)
    said = [t for t in texts if "battery" in t.lower()]
    assert said == ["Low battery level, return advised", "Critical battery level",
                    "Emergency battery level, land now"]
    assert list(dict.fromkeys(modes)) == ["AUTO_LOITER", "AUTO_RTL", "AUTO_LAND"]


def test_px4_battery_warns_only_by_default():
    sim, net, c = make(config=realistic(), start_altitude_m=10, integrator="rk4")
    set_param(c, "SIM_BATT_CAP_AH", 0.25)
    modes, texts = _flight_log(c, net, sim, 80)
    assert "Emergency battery level, land now" in texts and set(modes) == {"AUTO_LOITER"}


def test_ardupilot_low_voltage_failsafe_lands_after_its_timer():
    """BATT_LOW_VOLT 15 V, BATT_FS_LOW_ACT 1: 10 s below it, "Battery 1 is low", and LAND."""
    sim, net, c = make("ardupilot", config=realistic(), start_altitude_m=10, integrator="rk4")
    set_param(c, "BATT_LOW_VOLT", 15.0)
    set_param(c, "BATT_FS_LOW_ACT", 1.0)
    set_param(c, "SIM_BATT_CAP_AH", 0.25)
    v = sim.vehicles[0]
    below = None
    for k in range(90):
        net.run(1.0)
        if below is None and sim.fleet.aux[0, rec.BAT_V] < 15.0:
            below = k
        if v.mode.name == "LAND":
            break
    texts = [m.text for m in c.take("STATUSTEXT")]
    assert v.mode.name == "LAND" and below is not None and 9 <= k - below <= 12
    assert any(t.startswith("Battery 1 is low 14.") and t.endswith(" mAh") for t in texts)


# --- motor failures ---------------------------------------------------------------------------

def test_one_motor_off_spins_up_in_yaw_and_descends():
    """On the quaternion body, hovering at 20 m: motor 1 (front, CCW) off, the mixer not told.
    It tumbles; within 1.5 s the yaw rate passes 2 rad/s (the unbalanced reaction torque) and the
    vehicle has lost more than 2 m (it reaches the ground within 2.5 s); the same vehicle with
    every motor working holds (|r| < 0.01, 0.1 m)."""
    def fly(fail):
        f = Fleet(realistic(), dt=0.01, integrator="rk4")
        f.reset(0, HOVER, armed=True)
        f.step(100)
        if fail:
            f.fail_motor(0, 0, rec.MOTOR_OFF)
        f.step(150)
        return f.ws[0]
    w = fly(True)
    assert abs(w[rec.R]) > 2.0 and w[rec.Z] > -18.0 and w[rec.W_1] < 1.0
    w = fly(False)
    assert abs(w[rec.R]) < 0.01 and abs(w[rec.Z] + 20) < 0.1


def test_a_stuck_motor_keeps_its_speed():
    f = Fleet(realistic(), dt=0.01, integrator="rk4")
    f.reset(0, HOVER, armed=True)
    f.step(100)
    before = f.ws[0, rec.W_3]
    f.fail_motor(0, 2, rec.MOTOR_STUCK)
    f.ws[0, rec.C_ZDOT] = -2.0  # climb: the other three speed up
    f.step(100)
    assert f.ws[0, rec.W_3] == before and f.ws[0, rec.W_1] > before + 10


def test_sim_engine_mul_degrades_the_masked_motor_on_the_paper_airframe_too():
    """SIM_ENGINE_FAIL bit 0, SIM_ENGINE_MUL 0.5: motor 1 gives half its thrust, T = kT·(½Ω1² + …);
    the paper airframe (ideal actuators) flies its motors then, and falls off its hover."""
    for config in (realistic(), paper()):
        c = config.replace_param("SIM_ENGINE_FAIL", 1).replace_param("SIM_ENGINE_MUL", 0.5)
        f = Fleet(c, dt=0.01, integrator="rk4")
        f.reset(0, HOVER, armed=True)
        f.step(50)
        w = f.ws[0]
        q = w[rec.W_1 : rec.W_1 + 4] ** 2
        assert w[rec.U_T] == pytest.approx(c.plant.kt * (0.5 * q[0] + q[1:].sum()), rel=1e-12)
        assert abs(w[rec.THETA]) > 0.01  # pitched by the lost front thrust


def test_inject_failure_is_gated_by_sys_failure_en_and_stops_the_motor():
    sim, net, c = make(config=realistic(), start_altitude_m=20, integrator="rk4")
    unit, off = M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF
    assert cmd(c, M.MAV_CMD_INJECT_FAILURE, unit, off, 1) == M.MAV_RESULT_DENIED
    assert "Failure injection disabled" in [m.text for m in c.take("STATUSTEXT")]
    set_param(c, "SYS_FAILURE_EN", 1, M.MAV_PARAM_TYPE_INT32)
    assert cmd(c, M.MAV_CMD_INJECT_FAILURE, unit, M.FAILURE_TYPE_SLOW, 1) == M.MAV_RESULT_UNSUPPORTED
    assert cmd(c, M.MAV_CMD_INJECT_FAILURE, unit, off, 5) == M.MAV_RESULT_DENIED
    assert cmd(c, M.MAV_CMD_INJECT_FAILURE, unit, off, 1) == M.MAV_RESULT_ACCEPTED
    net.run(1.5)
    w = sim.vehicles[0].row
    assert abs(w[rec.R]) > 2.0 and w[rec.Z] > -18.0
    sim, net, c = make("ardupilot")
    assert cmd(c, M.MAV_CMD_INJECT_FAILURE, unit, off, 1) == M.MAV_RESULT_UNSUPPORTED
