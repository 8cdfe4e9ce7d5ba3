"""The physics tick, compiled: one fixed chain of stages, each in a module of its own.

One tick of one vehicle, on its record row (core/record.py), in this order:

0. environment model/environment.py, with an auxiliary record: the wind (steady, turbulence, gust)
1. estimation  the state the controller acts on: estimation/truth.py (the true state: the
               paper measures all twelve), or the filter's estimate of it (SIM_SENSORS 1: the
               estimate stage 8 made at the end of the last tick)
2. outer loop  control/outer_loop.py, with a position/velocity target: attitude, ż references
3. controller  by the row's ATT_CTRL: control/paper_pid.py (0: the four PID laws of paper
               section 3; on the quaternion body in the body-rate mode, their quaternion form,
               control/quat_rates.py) or control/geometric.py (1: on SO(3); 2: its SE(3) form,
               thrust and attitude from the outer loop's acceleration) → T, M1, M2, M3
4. actuators   model/actuators.py: mixer A⁻¹ → rotor speeds, motor model (limits, delay, lag,
               failed motors) → the thrust and moments applied (ideal actuators: A·A⁻¹ is the
               identity); model/battery.py, with a battery: the rotors' power drawn, the voltage
               whose sag limits the next tick's rotor speeds
5. rigid body  one explicit-Euler or RK4 step of section 2.4, inputs held, by the row's SIM_BODY:
               model/rigid_body.py (0: Euler angles, the paper's) or model/rigid_body_quat.py
               (1: a unit quaternion, every attitude; with body drag on the air-relative
               velocity, model/aerodynamics.py, inside its derivatives)
6. contact     model/contact.py: the non-finite guard, the Euler-singularity guard (Euler body
               only), the ground
7. sensors     model/sensors.py (SIM_SENSORS 1): IMU, barometer, GNSS, magnetometer read the step
8. filter      estimation/ekf.py (SIM_SENSORS 1): the EKF takes the readings → the estimate of
               the new state

Everything is a pure function of the row (and the vehicle's auxiliary record, when it has one) and
dt; no clock, no I/O; the environment's random draws and the sensors' noise come from
counter-based streams (core/streams.py), a pure function of the seed, the vehicle and the
tick. One implementation serves one vehicle (the SITL) and 10⁶
(batches): `advance(w, aux, dt, integrator, n)` runs n ticks of one row, and `step` runs it over
every row of a batch. Within a call, what one tick hands the next (state, controller memory, the
references it moves, rotor speeds) is kept in locals and written back once, and the outputs no later
tick reads (the applied thrust and moments, the P, I, D terms, the ideal mixer's rotor speeds) are
written for the last tick only: every column ends bit for bit as after n calls of one tick.

numba keys each compiled function's on-disk cache on its own file only, and the tick inlines the
stages from other files: core/jit_cache.py (run by `import quadsitl`, before anything compiled is
called) drops the cached machine code whenever any of them changes, so an edited stage is never run
stale.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadsitl.control import geometric, outer_loop, paper_pid, quat_rates
from quadsitl.core.record import (
    AIRSPEED, I_VX, I_VY, WIND_D, WIND_E, WIND_N, C_MODE, C_P, C_PHI, C_PSI, C_THETA, C_ZDOT, E_PITCH, E_ROLL, E_YAW, E_ZVEL, G_AWU, G_M_MAX,
    G_MZ_MAX, I_PITCH, I_ROLL, I_YAW, I_ZVEL, K_BODY, K_G, K_MASS, K_TILT_GUARD, MODE_POS_XY,
    MODE_POS_Z, MODE_RATES, MODE_VEL_XY, MODE_VEL_Z, MOT_W, P, PHI, PID_ROLL, PSI, Q_W, Q_X, Q_Y, Q_Z, RING_IDX,
    AUX_WIDTH, K_EST_TRUTH, K_SENSORS, S_ARMED, S_LANDED, S_STATUS, STATUS_NONFINITE, STATUS_SINGULAR, THETA, U_M1, U_M2,
    U_M3, U_T, VX, VY, VZ, WIDTH, X, Y, Z,
)
from quadsitl.core.record import G_CTRL  # ATT_CTRL, the controller's choice
from quadsitl.core.attitude import quat_from_euler_compiled
from quadsitl.estimation import ekf, truth
from quadsitl.model import (
    aerodynamics, actuators, battery, contact, environment, rigid_body, rigid_body_quat, sensors,
)

EULER, RK4 = 0, 1
INTEGRATORS = {"euler": EULER, "rk4": RK4}

_OUTER = MODE_POS_XY | MODE_VEL_XY | MODE_POS_Z | MODE_VEL_Z
_HORIZONTAL = MODE_POS_XY | MODE_VEL_XY


@njit(cache=True, inline="always")
def _run(w, aux, dt, integrator, n_steps, armed, mode, awu, ideal, quat, sensed, trace):
    """advance's loop, for the flags given (constant within a call), on a vehicle not stopped: the
    chain of stages once per tick, in the order of the module docstring. quat: the quaternion
    body, whose attitude qa is carried beside the twelve states; sensed: the sensors and the filter
    (SIM_SENSORS), in the vehicle's auxiliary record; trace: empty, or 12·n_steps floats that
    receive the twelve states after each tick (advance_traced)."""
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
    ivel = (w[I_VX], w[I_VY])  # the outer loop's velocity integrals
    drag = aerodynamics.coefficients(aux) if quat else (0.0, 0.0, 0.0, 0.0)  # (aux: the body has one)
    air = quat and aerodynamics.any_drag(drag)  # (the Euler body is the paper's: no air)
    wind = (0.0, 0.0, 0.0)
    bat = has_aux and battery.on(w)
    landed = w[S_LANDED]
    mmax = w[G_M_MAX]
    mzmax = w[G_MZ_MAX]
    guard = w[K_TILT_GUARD]
    body = rigid_body.constants(w)
    gains = paper_pid.gains(w)
    geo = w[G_CTRL] != 0.0  # ATT_CTRL: the geometric controller instead of the PID
    se3 = w[G_CTRL] == geometric.SE3  # its SE(3) form, where the outer loop gives an acceleration
    acc = (0.0, 0.0)  # the outer loop's desired horizontal acceleration
    mg = w[K_MASS] * w[K_G]
    zero = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    u = (0.0, 0.0, 0.0, 0.0)  # the applied thrust and moments of the last tick
    cu = u  # what the controller asked for (the ideal mixer's rotor speeds come from it)
    terms = zero
    ks = sensors.keys(w, aux) if sensed else (np.uint64(0), np.uint64(0), np.uint64(0), np.uint64(0))
    on_truth = w[K_EST_TRUTH] != 0.0
    filtered = sensed and not on_truth  # flies on the filter's estimate
    xf = ekf.estimate_now(aux) if sensed else zero  # the filter's estimate of the state x
    for _ in range(n_steps):
        if has_aux:
            wind = environment.wind(w, aux, dt, x, landed != 0.0)
        xe = xf if filtered else truth.estimate(x)  # what the controller acts on
        if armed:
            if mode & _OUTER:
                c4 = outer_loop.references(w, mode, xe[X], xe[Y], xe[Z], xe[VX], xe[VY], xe[PSI],
                                           cmd[0], cmd[1], cmd[3], cmd[4], ivel[0], ivel[1], dt,
                                           landed != 0.0)
                cmd = (c4[0], c4[1], cmd[2], c4[2], c4[3])
                ivel = (c4[4], c4[5])
                acc = (c4[6], c4[7])
            if quat and mode & MODE_RATES and not geo:
                thrust, m1, m2, m3, terms, mem, cmd = quat_rates.control(
                    w, dt, mode, awu, mmax, mzmax, gains, mg, xe,
                    geometric.attitude(xe, qa, quat, aux, filtered), mem, cmd, landed != 0.0)
            elif geo:
                qe = geometric.attitude(xe, qa, quat, aux, filtered)
                if se3 and mode & _HORIZONTAL:
                    thrust, m1, m2, m3, terms, mem, cmd = geometric.control_se3(
                        w, dt, mode, mmax, mzmax, gains, mg, xe, qe, mem, cmd, landed != 0.0, acc)
                else:
                    thrust, m1, m2, m3, terms, mem, cmd = geometric.control(
                        w, dt, mode, mmax, mzmax, gains, mg, xe, qe, mem, cmd, landed != 0.0)
            else:
                thrust, m1, m2, m3, terms, mem, cmd = paper_pid.control(
                    w, dt, mode, awu, mmax, mzmax, gains, mg, xe[PHI], xe[THETA], xe[PSI], xe[P],
                    xe[VZ], mem, cmd, landed != 0.0)
        else:
            mem = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            ivel = (0.0, 0.0)
            thrust, m1, m2, m3, terms = 0.0, 0.0, 0.0, 0.0, zero
        cu = (thrust, m1, m2, m3)
        if ideal:
            u = cu
            if bat:
                mot = actuators.rotor_commands(w, thrust, m1, m2, m3)
        else:
            vscale = battery.speed_scale(w, aux) if bat else 1.0
            t_, a_, b_, c_, mot, idx = actuators.motors(w, aux, dt, thrust, m1, m2, m3, mot, idx,
                                                        vscale)
            u = (t_, a_, b_, c_)
        if bat:
            battery.step(w, aux, dt, mot)  # the rotors' power drawn over the tick
        if air:
            if integrator == EULER:
                n, qn = rigid_body_quat.euler_step(body, dt, x, qa, u, (drag, wind))
            else:
                n, qn = rigid_body_quat.rk4_step(body, dt, x, qa, u, (drag, wind))
        elif quat:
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
        x0, q0 = x, qa
        x, landed = contact.ground(n)
        if quat:
            qa = rigid_body_quat.after_contact(x, landed, qn)
        if sensed:
            if not quat:
                q0 = quat_from_euler_compiled(x0[6], x0[7], x0[8])
                qa = quat_from_euler_compiled(x[6], x[7], x[8])
            sensors.sample(w, aux, dt, x0, q0, x, qa, ks)
            xf = ekf.step(w, aux, dt)  # the estimate of the new state, for the next tick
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
    w[I_VX] = ivel[0]
    w[I_VY] = ivel[1]
    w[WIND_N] = wind[0]
    w[WIND_E] = wind[1]
    w[WIND_D] = wind[2]
    w[AIRSPEED] = environment.airspeed(x, wind)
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
    # The one function that holds the tick's loop: compiled once, for advance and its traced form.
    advance_traced(w, aux, dt, integrator, n_steps, aux[:0])


@njit(cache=True, _nrt=False)
def advance_traced(w, aux, dt, integrator, n_steps, trace):
    """advance, also writing the twelve states after each tick k to trace[12·k : 12·k + 12] (trace:
    12·n_steps floats; a vehicle stopped before or during the call repeats where it stopped): what
    a caller that needs every tick's state gets without a call per tick."""
    if w[S_STATUS] != 0.0:
        if trace.shape[0] != 0:
            for j in range(n_steps):
                for c in range(12):
                    trace[12 * j + c] = w[c]
        return
    if n_steps <= 0:
        return
    ideal = actuators.ideal(w, aux)
    # Fleet gives a vehicle on the quaternion body an auxiliary record; one without stays Euler.
    quat = w[K_BODY] != 0.0 and aux.shape[0] == AUX_WIDTH
    if (integrator == EULER and ideal and not quat and w[S_ARMED] != 0.0 and int(w[C_MODE]) == 0
            and w[G_AWU] == 0.0 and w[K_SENSORS] == 0.0):
        # The paper's setting: the same loop with these flags as constants, so that the compiler
        # drops the branches they decide (measured ≈ 10 % faster).
        _run(w, aux, dt, EULER, n_steps, True, 0, False, True, False, False, trace)
    else:
        _run(w, aux, dt, integrator, n_steps, w[S_ARMED] != 0.0, int(w[C_MODE]), w[G_AWU] != 0.0,
             ideal, quat, w[K_SENSORS] != 0.0 and aux.shape[0] == AUX_WIDTH, trace)


@njit(cache=True, _nrt=False)
def settle(w, aux, dt, n_steps):
    """Run the sensors and the filter n_steps ticks on the vehicle held at its state (a vehicle
    standing before it flies: the filter converges on what it can observe at rest)."""
    x = (w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7], w[8], w[9], w[10], w[11])
    q = (aux[Q_W], aux[Q_X], aux[Q_Y], aux[Q_Z]) if w[K_BODY] != 0.0 else \
        quat_from_euler_compiled(x[6], x[7], x[8])
    x = (x[0], x[1], x[2], 0.0, 0.0, 0.0, x[6], x[7], x[8], 0.0, 0.0, 0.0)
    ks = sensors.keys(w, aux)
    for _ in range(n_steps):
        sensors.sample(w, aux, dt, x, q, x, q, ks)
        ekf.step(w, aux, dt)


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
