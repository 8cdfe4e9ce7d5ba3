"""The battery as each autopilot sees and acts on it: what SYS_STATUS and BATTERY_STATUS report,
and the low / critical / emergency failsafes of each personality (docs/environment.md, "Battery").

PX4 (Commander's failsafe, fromBatteryWarningActParam): warnings on the remaining charge, low below
BAT_LOW_THR, critical below BAT_CRIT_THR, emergency below BAT_EMERGEN_THR; COM_LOW_BAT_ACT: 0 warn
only, 1 return at critical and emergency, 2 land at critical and emergency, 3 return at critical,
land at emergency. ArduCopter (AP_BattMonitor): low when the voltage stays below BATT_LOW_VOLT for
BATT_LOW_TIMER (10 s), critical below BATT_CRT_VOLT (0: off); the actions BATT_FS_LOW_ACT /
BATT_FS_CRT_ACT: 0 none, 1 land, 2 RTL, 3 SmartRTL or RTL (RTL here: no SmartRTL), 4 SmartRTL or
land (land), 5 terminate (disarm). Levels only ever rise, as in both."""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core import record as rec
from quadsitl.model.battery import CELL_FULL_V

BATT_LOW_TIMER_S = 10.0  # ArduPilot's BATT_LOW_TIMER default
NONE, LOW, CRITICAL, EMERGENCY = 0, 1, 2, 3
CHARGE_STATE = {NONE: M.MAV_BATTERY_CHARGE_STATE_OK, LOW: M.MAV_BATTERY_CHARGE_STATE_LOW,
                CRITICAL: M.MAV_BATTERY_CHARGE_STATE_CRITICAL,
                EMERGENCY: M.MAV_BATTERY_CHARGE_STATE_EMERGENCY}
IDEAL_V = 16.2  # the ideal supply's voltage (no battery model): a 4S pack at rest


@dataclass(frozen=True)
class Pack:
    """The pack as a power monitor measures it."""

    voltage_v: float
    current_a: float
    used_mah: float
    remaining: float  # 0..1
    time_remaining_s: float  # at the present current (0: unknown)


def pack(vehicle) -> Pack:
    """The battery of vehicle's row now (the ideal supply's fixed reading without a model)."""
    w = vehicle.row
    cap = w[rec.K_BATT_CAP]
    aux = vehicle.fleet.aux[vehicle.i]
    if cap <= 0.0 or aux.shape[0] == 0:
        return Pack(IDEAL_V, -1.0, -1.0, 1.0, 0.0)
    used = aux[rec.BAT_USED]
    remaining = max(1.0 - used / (3600.0 * cap), 0.0)
    v = aux[rec.BAT_V] or aux[rec.K_BATT_CELLS] * CELL_FULL_V  # before the first tick: at rest, full
    i = aux[rec.BAT_I]
    return Pack(v, i, used / 3.6, remaining, remaining * 3600.0 * cap / i if i > 0.0 else 0.0)


class BatteryFailsafe:
    """One vehicle's battery monitor: the level reached, the STATUSTEXT and the action."""

    def __init__(self, vehicle) -> None:
        self.v = vehicle
        self.level = NONE
        self._below_since: float | None = None

    def update(self, t: float) -> None:
        v = self.v
        if v.row[rec.K_BATT_CAP] <= 0.0 or not v.armed:  # (the cheaper test first: most have no battery)
            self._below_since = None
            return
        p = pack(v)
        level = self._px4(p) if v.p.name == "px4" else self._ardupilot(p, t)
        if level > self.level:
            self.level = level
            self._act(level, p, t)

    def _px4(self, p: Pack) -> int:
        b = self.v.config.battery
        return (EMERGENCY if p.remaining < b.emergency_thr else CRITICAL if p.remaining < b.crit_thr
                else LOW if p.remaining < b.low_thr else NONE)

    def _ardupilot(self, p: Pack, t: float) -> int:
        b = self.v.config.battery
        if b.crit_volt > 0.0 and p.voltage_v < b.crit_volt:
            return CRITICAL
        if b.low_volt > 0.0 and p.voltage_v < b.low_volt:
            if self._below_since is None:
                self._below_since = t
            return LOW if t - self._below_since >= BATT_LOW_TIMER_S else NONE
        self._below_since = None
        return NONE

    def _act(self, level: int, p: Pack, t: float) -> None:
        v = self.v
        b = v.config.battery
        if v.p.name == "px4":
            text = {LOW: "Low battery level, return advised", CRITICAL: "Critical battery level",
                    EMERGENCY: "Emergency battery level, land now"}[level]
            v.emit(M.MAV_SEVERITY_WARNING if level == LOW else M.MAV_SEVERITY_CRITICAL, text)
            action = {0: None, 1: "rtl", 2: "land", 3: "rtl" if level == CRITICAL else "land"}[
                b.low_action] if level >= CRITICAL else None
        else:
            name = "low" if level == LOW else "critical"
            v.emit(M.MAV_SEVERITY_WARNING if level == LOW else M.MAV_SEVERITY_CRITICAL,
                   f"Battery 1 is {name} {p.voltage_v:.2f}V used {p.used_mah:.0f} mAh")
            act = b.fs_low_act if level == LOW else b.fs_crt_act
            action = {0: None, 1: "land", 2: "rtl", 3: "rtl", 4: "land", 5: "terminate"}[act]
        if action is None or v.landed:
            return
        if action == "rtl":
            v.return_to_launch(t)
        elif action == "land":
            v.land(t)
        else:
            v.disarm("Battery failsafe: terminate")
