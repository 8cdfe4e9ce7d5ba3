"""The battery (docs/environment.md, "Battery"): a pack of SIM_BATT_CELLS LiPo cells of
SIM_BATT_CAP_AH, its open-circuit voltage a function of the state of charge, an internal
resistance, and the current the rotors' power draws; the terminal voltage's sag limits the rotors'
top speed (a motor's speed is its Kv times its voltage). SIM_BATT_CAP_AH 0: no battery model (the
paper's ideal supply).

    P_shaft = Σ kQ·Ω_i³            (each rotor's drag torque times its speed)
    P = P_shaft / η                 (η = SIM_BATT_EFF, motors and ESCs)
    V = E − I·R,  P = V·I      ⇒   I = (E − √(E² − 4·R·P)) / (2·R)   (E the pack's OCV, R = SIM_BATT_RES)
    Q̇_used = I,  SoC = 1 − Q_used / capacity
    Ω_max(V) = SIM_OMEGA_MAX · V / (n·4.2 V)

The stage runs after the actuators; the voltage it leaves limits the next tick's rotors."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from quadsitl.core.record import BAT_I, BAT_USED, BAT_V, K_BATT_CAP, K_BATT_CELLS, K_BATT_EFF, K_BATT_RES, K_KQ

# A LiPo cell's open-circuit voltage against its state of charge (0, 0.05, …, 1), resting.
SOC_TABLE = np.linspace(0.0, 1.0, 21)
OCV_TABLE = np.array([3.27, 3.61, 3.69, 3.71, 3.73, 3.75, 3.77, 3.78, 3.79, 3.80, 3.82, 3.84, 3.85,
                      3.87, 3.91, 3.95, 3.98, 4.02, 4.08, 4.11, 4.20])
CELL_FULL_V = 4.20


@njit(cache=True, inline="always")
def on(w):
    return w[K_BATT_CAP] > 0.0


@njit(cache=True, inline="always")
def soc(w, aux):
    """The state of charge, 0..1 (0 once the capacity is used up)."""
    return max(1.0 - aux[BAT_USED] / (3600.0 * w[K_BATT_CAP]), 0.0)


@njit(cache=True, inline="always")
def cell_ocv(s):
    """The open-circuit voltage of one cell at state of charge s (linear between the table's rows)."""
    s = min(max(s, 0.0), 1.0)
    k = min(int(s * 20.0), 19)
    f = s * 20.0 - k
    return OCV_TABLE[k] + f * (OCV_TABLE[k + 1] - OCV_TABLE[k])


@njit(cache=True, inline="always")
def speed_scale(w, aux):
    """The rotors' top speed as a fraction of SIM_OMEGA_MAX at the last tick's terminal voltage
    (1 before the first tick has drawn on the pack)."""
    v = aux[BAT_V]
    return v / (aux[K_BATT_CELLS] * CELL_FULL_V) if v > 0.0 else 1.0


@njit(cache=True, inline="always")
def current(e, r, p):
    """The current that delivers power p from a source of EMF e and resistance r (at most the
    maximum-power current e/2r, where the pack cannot give more)."""
    if r <= 0.0:
        return p / e
    disc = e * e - 4.0 * r * p
    return (e - math.sqrt(disc)) / (2.0 * r) if disc > 0.0 else e / (2.0 * r)


# Called, not inlined: inlined, this stage's code was compiled into every copy of the tick's loop
# (the kernel's entry points each hold two), which made the first start's compilation ≈ 10× longer;
# the call costs a few ns on vehicles that run this stage.
@njit(cache=True)
def step(w, aux, dt, mot):
    """Draw the rotors' power (rotor speeds mot) for dt: the pack's current, charge used and
    terminal voltage, in aux."""
    kq = w[K_KQ]
    p = kq * (mot[0] ** 3 + mot[1] ** 3 + mot[2] ** 3 + mot[3] ** 3) / aux[K_BATT_EFF]
    e = aux[K_BATT_CELLS] * cell_ocv(soc(w, aux))
    r = aux[K_BATT_RES]
    i = current(e, r, p)
    aux[BAT_I] = i
    aux[BAT_V] = e - i * r
    aux[BAT_USED] += i * dt
