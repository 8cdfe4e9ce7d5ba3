"""The physics tick, compiled: one fixed chain of stages, each in a module of its own.

One tick of one vehicle, on its record row (core/record.py), in this order:

1. estimation  estimation/truth.py: the state the controller acts on (the true state: the
               paper measures all twelve; a filter goes here, reading the sensors)
2. outer loop  control/outer_loop.py, with a position/velocity target: attitude, ż references
3. controller  by the row's ATT_CTRL: control/paper_pid.py (0: the four PID laws of paper
               section 3) or control/geometric.py (1: on SO(3)) → T, M1, M2, M3
4. actuators   model/actuators.py: mixer A⁻¹ → rotor speeds, motor model (limits, delay, lag)
               → the thrust and moments applied (ideal actuators: A·A⁻¹ is the identity)
5. rigid body  one explicit-Euler or RK4 step of section 2.4, inputs held, by the row's SIM_BODY:
               model/rigid_body.py (0: Euler angles, the paper's) or model/rigid_body_quat.py
               (1: a unit quaternion, every attitude)
6. contact     model/contact.py: the non-finite guard, the Euler-singularity guard (Euler body
               only), the ground

Everything is a pure function of the row (and the vehicle's auxiliary record, when it has one) and
dt; no clock, no I/O, no random numbers. One implementation serves one vehicle (the SITL) and 10⁶
(batches): `advance(w, aux, dt, integrator, n)` runs n ticks of one row, and `step` runs it over
every row of a batch. Within a call, what one tick hands the next (state, controller memory, the
references it moves, rotor speeds) is kept in locals and written back once, and the outputs no later
tick reads (the applied thrust and moments, the P, I, D terms, the ideal mixer's rotor speeds) are
written for the last tick only: every column ends bit for bit as after n calls of one tick.

numba keys each compiled function's on-disk cache on its own file only, and the tick inlines the
stages from other files: core/jit_cache.py drops the cached machine code whenever any of them
changes, so an edited stage is never run stale.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadsitl.control import geometric, outer_loop, paper_pid
from quadsitl.core import jit_cache
from quadsitl.core.record import (
    C_MODE, C_P, C_PHI, C_PSI, C_THETA, C_ZDOT, E_PITCH, E_ROLL, E_YAW, E_ZVEL, G_AWU, G_M_MAX,
    G_MZ_MAX, I_PITCH, I_ROLL, I_YAW, I_ZVEL, K_BODY, K_G, K_MASS, K_TILT_GUARD, MODE_POS_XY,
    MODE_POS_Z, MODE_VEL_XY, MODE_VEL_Z, MOT_W, P, PHI, PID_ROLL, PSI, Q_W, Q_X, Q_Y, Q_Z, RING_IDX,
    AUX_WIDTH, S_ARMED, S_LANDED, S_STATUS, STATUS_NONFINITE, STATUS_SINGULAR, THETA, U_M1, U_M2,
    U_M3, U_T, VX, VY, VZ, WIDTH, X, Y, Z,
)
from quadsitl.core.record import G_CTRL  # ATT_CTRL, the controller's choice
from quadsitl.estimation import truth
from quadsitl.model import actuators, contact, rigid_body, rigid_body_quat

jit_cache.drop_if_stale()

EULER, RK4 = 0, 1
INTEGRATORS = {"euler": EULER, "rk4": RK4}

_OUTER = MODE_POS_XY | MODE_VEL_XY | MODE_POS_Z | MODE_VEL_Z


@njit(cache=True, inline="always")
def _run(w, aux, dt, integrator, n_steps, armed, mode, awu, ideal, quat, trace):
    """advance's loop, for the flags given (constant within a call), on a vehicle not stopped: the
    chain of stages once per tick, in the order of the module docstring. quat: the quaternion
    body, whose attitude qa is carried beside the twelve states. trace: empty, or 12·n_steps floats
    that receive the twelve states after each tick (advance_traced)."""
    status = 0.0
    traced = trace.shape[0] != 0
    done = 0
    x = (w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7], w[8], w[9], w[10], w[11])
    mem = (w[I_ROLL], w[I_PITCH], w[I_YAW], w[I_ZVEL], w[E_ROLL], w[E_PITCH], w[E_YAW], w[E_ZVEL])
    cmd = (w[C_PHI], w[C_THETA], w[C_PSI], w[C_P], w[C_ZDOT])
    mot = (w[MOT_W], w[MOT_W + 1], w[MOT_W + 2], w[MOT_W + 3])
    has_aux = aux.shape[0] == AUX_WIDTH
    qa = (aux[Q_W], aux[Q_X], aux[Q_Y], aux[Q_Z]) if quat else (1.0, 0.0, 0.0, 0.0)
    idx = int(aux[RING_IDX]) if has_aux else 0
    landed = w[S_LANDED]
    mmax = w[G_M_MAX]
    mzmax = w[G_MZ_MAX]
    guard = w[K_TILT_GUARD]
    body = rigid_body.constants(w)
    gains = paper_pid.gains(w)
    geo = w[G_CTRL] != 0.0  # ATT_CTRL: the geometric controller instead of the PID
    mg = w[K_MASS] * w[K_G]
    zero = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    u = (0.0, 0.0, 0.0, 0.0)  # the applied thrust and moments of the last tick
    cu = u  # what the controller asked for (the ideal mixer's rotor speeds come from it)
    terms = zero
    for _ in range(n_steps):
        xe = truth.estimate(x)  # what the controller and the outer loop act on
        if armed:
            if mode & _OUTER:
                c4 = outer_loop.references(w, mode, xe[X], xe[Y], xe[Z], xe[VX], xe[VY], xe[PSI],
                                           cmd[0], cmd[1], cmd[3], cmd[4])
                cmd = (c4[0], c4[1], cmd[2], c4[2], c4[3])
            if geo:
                thrust, m1, m2, m3, terms, mem, cmd = geometric.control(
                    w, dt, mode, mmax, mzmax, gains, mg, xe, geometric.attitude(xe, qa, quat), mem,
                    cmd, landed != 0.0)
            else:
                thrust, m1, m2, m3, terms, mem, cmd = paper_pid.control(
                    w, dt, mode, awu, mmax, mzmax, gains, mg, xe[PHI], xe[THETA], xe[PSI], xe[P],
                    xe[VZ], mem, cmd, landed != 0.0)
        else:
            mem = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            thrust, m1, m2, m3, terms = 0.0, 0.0, 0.0, 0.0, zero
        cu = (thrust, m1, m2, m3)
        if ideal:
            u = cu
        else:
            t_, a_, b_, c_, mot, idx = actuators.motors(w, aux, dt, thrust, m1, m2, m3, mot, idx)
            u = (t_, a_, b_, c_)
        if quat:
            if integrator == EULER:
                n, qn = rigid_body_quat.euler_step(body, dt, x, qa, u)
            else:
                n, qn = rigid_body_quat.rk4_step(body, dt, x, qa, u)
        else:
            qn = qa
            if integrator == EULER:
                n = rigid_body.euler_step(body, dt, x, u)
            else:
                n = rigid_body.rk4_step(body, dt, x, u)
        if not contact.finite(n):  # (a non-finite quaternion gives non-finite angles)
            status = STATUS_NONFINITE  # keep the last finite state, for diagnosis
            break
        if not quat and abs(n[THETA]) >= guard:
            x = n
            status = STATUS_SINGULAR
            break
        x, landed = contact.ground(n)
        if quat:
            qa = rigid_body_quat.after_contact(x, landed, qn)
        if traced:
            for c in range(12):
                trace[12 * done + c] = x[c]
        done += 1
    if traced:  # a vehicle that stopped stays where it stopped for the ticks it did not run
        for j in range(done, n_steps):
            for c in range(12):
                trace[12 * j + c] = x[c]
    for c in range(12):
        w[c] = x[c]
    if quat:
        aux[Q_W] = qa[0]
        aux[Q_X] = qa[1]
        aux[Q_Y] = qa[2]
        aux[Q_Z] = qa[3]
    for j in range(8):
        w[I_ROLL + j] = mem[j]
    w[C_PHI] = cmd[0]
    w[C_THETA] = cmd[1]
    w[C_PSI] = cmd[2]
    w[C_P] = cmd[3]
    w[C_ZDOT] = cmd[4]
    w[S_STATUS] = status
    w[S_LANDED] = landed
    if ideal:
        mot = actuators.rotor_commands(w, cu[0], cu[1], cu[2], cu[3])
    elif has_aux:
        aux[RING_IDX] = idx
    actuators.write_rotors(w, mot)
    w[U_T] = u[0]
    w[U_M1] = u[1]
    w[U_M2] = u[2]
    w[U_M3] = u[3]
    for j in range(12):
        w[PID_ROLL + j] = terms[j]


# _nrt=False: the kernel allocates nothing and owns no memory, so it needs none of numba's reference
# counting; with it, every tick paid several atomic increments and decrements of the row's refcount
# (≈ 15 ns of ≈ 60 per vehicle-step).
@njit(cache=True, _nrt=False)
def advance(w, aux, dt, integrator, n_steps):
    """Advance one vehicle row by n_steps ticks of dt. A stopped vehicle (status ≠ ok) stays frozen.
    aux: the vehicle's auxiliary record (AUX_WIDTH floats: the motor-delay buffer, the quaternion
    body's attitude; empty when it needs none of it).

    What one tick carries to the next — state, controller memory, the references the outer loop and
    the rate integration move, rotor speeds — lives in locals for the whole call and is written back
    once; parameters, gains and the mode are the row's and do not change within a call. The outputs
    nothing reads back (the applied thrust and moments, the P, I, D terms, the rotor speeds) are
    written for the last tick run: every column ends exactly as after n_steps single calls."""
    _advance(w, aux, dt, integrator, n_steps, aux[:0])


@njit(cache=True, _nrt=False)
def advance_traced(w, aux, dt, integrator, n_steps, trace):
    """advance, also writing the twelve states after each tick k to trace[12·k : 12·k + 12] (trace:
    12·n_steps floats; a vehicle stopped before or during the call repeats where it stopped): what
    a caller that needs every tick's state gets without a call per tick."""
    if w[S_STATUS] != 0.0:
        for j in range(n_steps):
            for c in range(12):
                trace[12 * j + c] = w[c]
        return
    _advance(w, aux, dt, integrator, n_steps, trace)


@njit(cache=True, inline="always")
def _advance(w, aux, dt, integrator, n_steps, trace):
    if w[S_STATUS] != 0.0 or n_steps <= 0:
        return
    ideal = actuators.ideal(w)
    # Fleet gives a vehicle on the quaternion body an auxiliary record; one without stays Euler.
    quat = w[K_BODY] != 0.0 and aux.shape[0] == AUX_WIDTH
    if (integrator == EULER and ideal and not quat and w[S_ARMED] != 0.0 and int(w[C_MODE]) == 0
            and w[G_AWU] == 0.0):
        # The paper's setting: the same loop with these flags as constants, so that the compiler
        # drops the branches they decide (measured ≈ 10 % faster).
        _run(w, aux, dt, EULER, n_steps, True, 0, False, True, False, trace)
    else:
        _run(w, aux, dt, integrator, n_steps, w[S_ARMED] != 0.0, int(w[C_MODE]), w[G_AWU] != 0.0,
             ideal, quat, trace)


@njit(cache=True, _nrt=False)
def tick(w, aux, dt, integrator):
    """Advance one vehicle row by one step of dt (advance for one tick)."""
    advance(w, aux, dt, integrator, 1)


@njit(cache=True)
def step(ws, auxs, dt, integrator, n_steps):
    """Advance every vehicle of the batch ws (N × WIDTH, with auxs N × AUX_WIDTH or N × 0) by
    n_steps ticks."""
    for i in range(ws.shape[0]):
        advance(ws[i], auxs[i], dt, integrator, n_steps)


@njit(cache=True)
def record(ws, auxs, dt, integrator, n_steps, cols, out):
    """As step, recording the columns cols of every vehicle: out[0] before the first tick and
    out[k + 1] after tick k (out has shape (n_steps + 1, N, len(cols))). A column is one of the
    row's, or WIDTH + c for column c of the auxiliary record (record.column)."""
    nc = cols.shape[0]
    for i in range(ws.shape[0]):
        w = ws[i]
        aux = auxs[i]
        for j in range(nc):
            out[0, i, j] = _read(w, aux, cols[j])
        for k in range(n_steps):
            advance(w, aux, dt, integrator, 1)
            for j in range(nc):
                out[k + 1, i, j] = _read(w, aux, cols[j])


@njit(cache=True, inline="always")
def _read(w, aux, col):
    return w[col] if col < WIDTH else aux[col - WIDTH]


def warm_up() -> None:
    """Compile (or load from the on-disk cache) what a tick runs, so that the first real tick is
    fast. record, the offline runner's, compiles on its first call and is left out: the SITL never
    calls it."""
    step(np.zeros((1, WIDTH)), np.zeros((1, 0)), 0.01, EULER, 0)  # compiles; runs nothing
