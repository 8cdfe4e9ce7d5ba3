"""What is measured of each flight, per controller (the definitions are DEFINITIONS, written into
comparison.json and the report).

The attitude error is the angle of the rotation between the attitude and the reference,
2·acos|q·q_d| (all three axes at once, so cross-coupling counts). A step's channel is its Euler
angle (deg; the quaternion body's φ, θ and continuous ψ) or ż (m/s); peak and overshoot are
scenario/metrics.py's (Table 4's definitions)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from quadsitl.compare.study import COLUMN, CONTROLLERS, DT, Flight
from quadsitl.core import record as rec
from quadsitl.scenario.metrics import channel_metrics
from quadsitl.viz.geometry import euler_to_quat

BAND_DEG = 1.0  # the ±1° band of settling and of the outcome
BAND_ZDOT = 0.05  # m/s: ż's band (5 % of the paper's 1 m/s step)
FINAL_S = 1.0  # the outcome looks at the last second
LIMIT_MARGIN = 0.005  # of Ω_max: a rotor this close to 0 or Ω_max counts as at its limit
DEFINITIONS = {
    "attitude_error_deg": "angle of the rotation from the reference to the attitude, 2·acos|q·q_d|",
    "overshoot_pct": "(peak − command)/command·100, peak = extreme in the command's direction "
                     "(≤ 0: never reached the command)",
    "rise_time_s": "from the first time the channel is at 10 % of the command to the first at 90 %",
    "settling_time_s": f"channel: last time outside ±{BAND_DEG:g}° (ż: ±{BAND_ZDOT:g} m/s) of the "
                       f"command; case: last time the attitude error exceeds {BAND_DEG:g}°; "
                       "null if outside at the end",
    "steady_error": "channel at the end minus the command (deg, ż m/s)",
    "final_error_deg": "attitude error at the end",
    "peak_rate_dps": "largest |Ω| of the body rates",
    "effort": "∫ Σᵢ (Ωᵢ − Ω_hover)² dt over the four rotor speeds, (rad/s)²·s, Ω_hover = √(m·g/(4·kT))",
    "altitude_change_m": "largest |z − z(0)|",
    "rotor_limit_s": f"time during which some rotor is within {100 * LIMIT_MARGIN:g} % of Ω_max of 0 "
                     "or of Ω_max, or beyond (the motor lag approaches a limit without reaching "
                     "it; ideal actuators: the mixer asked for speeds outside [0, Ω_max])",
    "rms_error_deg": "tracking: RMS attitude error from track_from_s on",
    "max_position_error_m": "position hold: largest horizontal distance from the held position",
    "final_position_error_m": "position hold: horizontal distance from the held position at the end",
    "max_error_deg": "largest attitude error",
    "outcome": "'diverged' if the kernel stopped or a value became non-finite; "
               "'reached the ground' if it did (contact levels the attitude); "
               f"'within ±{BAND_DEG:g}°' if the attitude error stays within {BAND_DEG:g}° for the last {FINAL_S:g} s; "
               f"else 'outside ±{BAND_DEG:g}°'",
}


def _f(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def attitude_error_deg(y: np.ndarray) -> np.ndarray:
    """(n,) attitude error of one controller's recorded columns y (n, COLS)."""
    q = y[:, [COLUMN["qw"], COLUMN["qx"], COLUMN["qy"], COLUMN["qz"]]]
    qd = euler_to_quat(y[:, COLUMN["c_phi"]], y[:, COLUMN["c_theta"]], y[:, COLUMN["c_psi"]])
    dot = np.abs(np.sum(q * qd, axis=1)) / np.linalg.norm(q, axis=1)
    return np.degrees(2.0 * np.arccos(np.minimum(dot, 1.0)))


def _last_outside(t: np.ndarray, outside: np.ndarray) -> float | None:
    """The settling convention of scenario/metrics.py, for any band."""
    if outside[-1]:
        return None
    if not outside.any():
        return float(t[0])
    return float(t[np.flatnonzero(outside)[-1]])


def _rise(t: np.ndarray, y: np.ndarray, command: float) -> float | None:
    s = y * math.copysign(1.0, command)
    c = abs(command)
    lo, hi = np.flatnonzero(s >= 0.1 * c), np.flatnonzero(s >= 0.9 * c)
    if hi.size == 0:
        return None
    return float(t[hi[0]] - t[lo[0]])


_CHANNEL = {"roll": ("phi", "deg"), "pitch": ("theta", "deg"), "yaw": ("psi", "deg"),
            "zdot": ("vz", "m/s")}


def channel(t: np.ndarray, y: np.ndarray, name: str, command: float) -> dict[str, Any]:
    col, unit = _CHANNEL[name]
    v = y[:, COLUMN[col]]
    v = np.degrees(v) if unit == "deg" else v
    base = channel_metrics(t, v, command, unit)
    band = BAND_DEG if unit == "deg" else BAND_ZDOT
    return {
        "unit": unit, "command": command, "peak": base["peak"], "t_peak_s": base["t_peak_s"],
        "overshoot_pct": _f(base["overshoot_pct"]), "rise_time_s": _rise(t, v, command),
        "settling_time_s": _last_outside(t, np.abs(v - command) > band),
        "steady_error": _f(float(v[-1] - command)),
    }


def hover_speed(flight: Flight) -> float:
    p = flight.config.plant
    return math.sqrt(p.mass_kg * p.gravity_m_s2 / (4.0 * p.kt))


def _at_limit(w: np.ndarray, omega_max: float) -> float:
    margin = LIMIT_MARGIN * omega_max
    return float(((w <= margin) | (w >= omega_max - margin)).any(axis=1).sum() * DT)


def controller(flight: Flight, i: int) -> dict[str, Any]:
    """The metrics of controller i (CONTROLLERS' order) in the flight."""
    t, y = flight.t, flight.out[:, i]
    case = flight.case
    finite = bool(np.isfinite(y).all())
    stopped = int(y[-1, COLUMN["status"]]) != rec.STATUS_OK
    err = attitude_error_deg(y)
    rates = np.degrees(np.linalg.norm(y[:, [COLUMN["p"], COLUMN["q"], COLUMN["r"]]], axis=1))
    w = y[1:, [COLUMN["w1"], COLUMN["w2"], COLUMN["w3"], COLUMN["w4"]]]
    last = t >= t[-1] - FINAL_S + 0.5 * DT
    if stopped or not finite:
        outcome = "diverged"
    elif y[:, COLUMN["landed"]].any():
        outcome = "reached the ground"  # contact levels the attitude: the error means nothing
    elif (err[last] <= BAND_DEG).all():
        outcome = f"within ±{BAND_DEG:g}°"
    else:
        outcome = f"outside ±{BAND_DEG:g}°"
    m: dict[str, Any] = {
        "outcome": outcome,
        "status": rec.STATUS_TEXT[int(y[-1, COLUMN["status"]])],
        "settling_time_s": _last_outside(t, err > BAND_DEG),
        "final_error_deg": _f(float(err[-1])),
        "max_error_deg": _f(float(err.max())),
        "peak_rate_dps": _f(float(rates.max())),
        "effort": _f(float(np.sum((w - hover_speed(flight)) ** 2) * DT)),
        "altitude_change_m": _f(float(np.abs(y[:, COLUMN["z"]] - y[0, COLUMN["z"]]).max())),
        "rotor_limit_s": _at_limit(w, flight.config.plant.omega_max_rad_s),
    }
    if case.kind == "hold":
        off = np.hypot(y[:, COLUMN["x"]], y[:, COLUMN["y"]])  # held: where it started, (0, 0)
        m["max_position_error_m"] = _f(float(off.max()))
        m["final_position_error_m"] = _f(float(off[-1]))
    if case.kind == "track":
        tracked = err[t >= case.track_from_s]
        m["rms_error_deg"] = _f(float(np.sqrt(np.mean(tracked**2))))
    if case.channels:
        m["channels"] = {name: channel(t, y, name, cmd) for name, cmd in case.channels}
    return m


def measure(flight: Flight) -> dict[str, Any]:
    """The flight's entry of comparison.json."""
    entry: dict[str, Any] = {"name": flight.case.name, "title": flight.case.title,
                             "kind": flight.case.kind, "condition": flight.condition,
                             "duration_s": flight.case.duration_s, "refused": flight.refused}
    if flight.refused is None:
        entry["controllers"] = {name: controller(flight, i) for i, name in enumerate(CONTROLLERS)}
    return entry
