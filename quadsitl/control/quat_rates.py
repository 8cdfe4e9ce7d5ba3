"""The body-rate mode (MODE_RATES) of the PID controller on the quaternion body: an attitude law on
quaternions, valid at every attitude, so that Acro and rate-only SET_ATTITUDE_TARGET setpoints fly
loops and flips (docs/sitl.md, "Manual control").

The paper's laws act on Euler-angle errors, and a reference moved along the Euler kinematics is
singular at ±90° of pitch. Here, as PX4's quaternion attitude control (mc_att_control
AttitudeControl::update) and ArduCopter's body-frame rate input (AC_AttitudeControl
input_rate_bf_roll_pitch_yaw) do:

- the reference q_d moves along the commanded body rates Ω_d, q_d ← q_d ⊗ exp(½ Ω_d dt) (Ω_d is
  constant over a tick, so the step is exact);
- the error is the rotation from the attitude q to the reference, q_e = q⁻¹ ⊗ q_d, taken the
  short way round (q_e.w ≥ 0), as the vector e = 2·vec(q_e) (sin(α/2) times the axis, twice);
- each body axis gets the paper's PID gains on it, with the derivative on the rate error:
  M_i = KP_i·e_i + KI_i·Σe_i·dt + KD_i·(ω_ff,i − ω_i), where ω_ff = R(q_e)·Ω_d is the commanded rate
  seen in the body frame. With KP = K_rate·K_att and KD = K_rate this is PX4's cascade
  (rate setpoint K_att·e + ω_ff, then a rate loop K_rate on it) without its limits.

Near level flight e is the Euler-angle error to first order, so the gains the paper tuned keep their
meaning. The reference is kept as the row's Euler angles (C_PHI, C_THETA, C_PSI), which every
attitude has; the conversion round trip is exact to rounding. The vertical channel is the PID's.
The Euler body keeps the paper's law: its state stops at SIM_TILT_GUARD in any case."""

from __future__ import annotations

from numba import njit

from quadsitl.control.paper_pid import _limit_integral, vertical
from quadsitl.core import quaternion as qt
from quadsitl.core.attitude import euler_from_quat_compiled, quat_from_euler_compiled
from quadsitl.core.record import C_Q, C_R, C_THRUST, MODE_COLLECTIVE, P, Q, R, VZ
from quadsitl.core.scalar import clamp, wrap_pi


@njit(cache=True, inline="always")
def reference(cmd, qc, rc, dt):
    """The reference after one tick of the commanded body rates (p from cmd, q and r given), as a
    quaternion and as the row's Euler references."""
    c_phi, c_theta, c_psi, c_p, c_zdot = cmd
    qd = quat_from_euler_compiled(c_phi, c_theta, c_psi)
    qd = qt.normalised(qt.mul(qd, qt.exp(c_p * dt, qc * dt, rc * dt)))
    phi, theta, psi = euler_from_quat_compiled(qd[0], qd[1], qd[2], qd[3])
    return qd, (phi, theta, wrap_pi(psi), c_p, c_zdot)


@njit(cache=True, inline="always")
def errors(q, qd, omega_d):
    """e = 2·vec(q⁻¹ ⊗ q_d), the short way round, and ω_ff = R(q⁻¹ ⊗ q_d)·Ω_d."""
    qe = qt.mul(qt.conj(q), qd)
    s = 2.0 if qe[0] >= 0.0 else -2.0
    ff = qt.rotate(qt.matrix(qe), omega_d[0], omega_d[1], omega_d[2])
    return (s * qe[1], s * qe[2], s * qe[3]), ff


@njit(cache=True, inline="always")
def _axis(kp, ki, kd, e, integral, ff, omega, dt, awu, limit, grounded):
    """One axis: the moment, the updated Σe·dt, and the P, I, D terms."""
    integral = 0.0 if grounded else integral + e * dt
    if awu:
        integral = _limit_integral(integral, ki, limit)
    tp, ti, td = kp * e, ki * integral, kd * (ff - omega)
    return clamp(tp + ti + td, -limit, limit), integral, tp, ti, td


# Called, not inlined, as geometric.control: only vehicles on the quaternion body in the body-rate
# mode run it, and inlined it would be compiled into every copy of the tick's loop.
@njit(cache=True)
def control(w, dt, mode, awu, mmax, mzmax, gains, mg, x, q, mem, cmd, grounded):
    """The quaternion law for row w in the body-rate mode, on the estimate x and its attitude q;
    the same arguments (gains: the PID's twelve) and results as paper_pid.control. The PID's
    e_{k−1} slots keep this law's errors, so the Euler laws take over smoothly when the mode
    changes."""
    kp_r, ki_r, kd_r, kp_p, ki_p, kd_p, kp_y, ki_y, kd_y, kp_z, ki_z, kd_z = gains
    omega_d = (cmd[3], w[C_Q], w[C_R])
    qd, cmd = reference(cmd, omega_d[1], omega_d[2], dt)
    e, ff = errors(q, qd, omega_d)
    m1, i_r, tp_r, ti_r, td_r = _axis(kp_r, ki_r, kd_r, e[0], mem[0], ff[0], x[P], dt, awu, mmax,
                                      grounded)
    m2, i_p, tp_p, ti_p, td_p = _axis(kp_p, ki_p, kd_p, e[1], mem[1], ff[1], x[Q], dt, awu, mmax,
                                      grounded)
    m3, i_y, tp_y, ti_y, td_y = _axis(kp_y, ki_y, kd_y, e[2], mem[2], ff[2], x[R], dt, awu, mzmax,
                                      grounded)
    thrust, i_z, e_z, tp_z, ti_z, td_z = vertical(
        kp_z, ki_z, kd_z, dt, mg, mode & MODE_COLLECTIVE, w[C_THRUST], x[VZ], cmd[4], mem[3],
        mem[7], grounded)
    terms = (tp_r, ti_r, td_r, tp_p, ti_p, td_p, tp_y, ti_y, td_y, tp_z, ti_z, td_z)
    return thrust, m1, m2, m3, terms, (i_r, i_p, i_y, i_z, e[0], e[1], e[2], e_z), cmd
