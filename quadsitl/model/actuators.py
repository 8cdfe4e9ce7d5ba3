"""The actuators: the mixer (Ω² = A⁻¹·u, from the Quad(+) layout of core/airframe.py) and the motor
model (rotor-speed limit, transport delay in the vehicle's ring buffer, first-order lag), and
A·Ω² back to the thrust and moments the rotors produce. With ideal actuators (the paper's) the
mixer only reports rotor speeds: A·A⁻¹ is the identity."""

from __future__ import annotations

import math

from numba import njit

from quadsitl.core.airframe import GEOMETRY, GEOMETRY_INV
from quadsitl.core.record import (
    AUX_WIDTH, K_ARM, K_DELAY_STEPS, K_KQ, K_KT, K_MOT_TAU, K_OMEGA_LIM, K_OMEGA_MAX, MOT_W, RING_0, W_1,
)


@njit(cache=True, inline="always")
def ideal(w):
    """No rotor-speed limit, no delay, no lag: u is applied as the controller computed it, and the
    rotor speeds are outputs only — nothing in the tick reads them back."""
    return int(w[K_DELAY_STEPS]) == 0 and w[K_MOT_TAU] == 0.0 and w[K_OMEGA_LIM] == 0.0


@njit(cache=True, inline="always")
def _omega(i, b0, b1, b2, b3):
    w2 = (GEOMETRY_INV[i, 0] * b0 + GEOMETRY_INV[i, 1] * b1
          + GEOMETRY_INV[i, 2] * b2 + GEOMETRY_INV[i, 3] * b3)
    return math.sqrt(max(w2, 0.0))


@njit(cache=True, inline="always")
def rotor_commands(w, thrust, m1, m2, m3):
    """The mixer, Ω² = A⁻¹·u, as rotor speeds (negative squares clamped to 0)."""
    kt = w[K_KT]
    lkt = w[K_ARM] * kt
    b0 = thrust / kt
    b1 = m1 / lkt
    b2 = m2 / lkt
    b3 = m3 / w[K_KQ]
    return (_omega(0, b0, b1, b2, b3), _omega(1, b0, b1, b2, b3), _omega(2, b0, b1, b2, b3),
            _omega(3, b0, b1, b2, b3))


@njit(cache=True, inline="always")
def _motor(aux, i, omega, speed, limit, omax, delay, idx, alpha):
    """Rotor i: speed limit, transport delay (the ring buffer in the vehicle's auxiliary record),
    first-order lag."""
    if limit:
        omega = min(omega, omax)
    if delay > 0:
        slot = RING_0 + 4 * idx + i
        delayed = aux[slot]
        aux[slot] = omega
        omega = delayed
    return speed + alpha * (omega - speed)


@njit(cache=True, inline="always")
def motors(w, aux, dt, thrust, m1, m2, m3, mot, idx):
    """Mixer and motor model (not ideal). Returns the thrust and moments the rotors produce, the
    rotor speeds and the ring buffer's next index."""
    c0, c1, c2, c3 = rotor_commands(w, thrust, m1, m2, m3)
    # A vehicle without an auxiliary record has no delay (Fleet gives every vehicle one when any
    # needs it).
    delay = int(w[K_DELAY_STEPS]) if aux.shape[0] == AUX_WIDTH else 0
    tau = w[K_MOT_TAU]
    limit = w[K_OMEGA_LIM] != 0.0
    omax = w[K_OMEGA_MAX]
    alpha = 1.0 - math.exp(-dt / tau) if tau > 0.0 else 1.0
    w0 = _motor(aux, 0, c0, mot[0], limit, omax, delay, idx, alpha)
    w1 = _motor(aux, 1, c1, mot[1], limit, omax, delay, idx, alpha)
    w2 = _motor(aux, 2, c2, mot[2], limit, omax, delay, idx, alpha)
    w3 = _motor(aux, 3, c3, mot[3], limit, omax, delay, idx, alpha)
    q0, q1, q2, q3 = w0 * w0, w1 * w1, w2 * w2, w3 * w3
    if delay > 0:
        idx = (idx + 1) % delay
    kt = w[K_KT]
    lkt = w[K_ARM] * kt
    return (kt * _row_sum(0, q0, q1, q2, q3), lkt * _row_sum(1, q0, q1, q2, q3),
            lkt * _row_sum(2, q0, q1, q2, q3), w[K_KQ] * _row_sum(3, q0, q1, q2, q3),
            (w0, w1, w2, w3), idx)


@njit(cache=True, inline="always")
def _row_sum(r, q0, q1, q2, q3):
    """Row r of A·Ω² without kT, l, kQ, summed rotor by rotor from 0 as the mixer always has."""
    return (((0.0 + GEOMETRY[r, 0] * q0) + GEOMETRY[r, 1] * q1) + GEOMETRY[r, 2] * q2) + GEOMETRY[r, 3] * q3


@njit(cache=True, inline="always")
def write_rotors(w, mot):
    """The rotor speeds: the motor model's lag state and the reported output (the same values)."""
    for i in range(4):
        w[MOT_W + i] = mot[i]
        w[W_1 + i] = mot[i]
