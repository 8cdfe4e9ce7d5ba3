"""The extended Kalman filter in the loop (SIM_SENSORS 1): an error-state EKF on a delayed horizon,
as PX4's EKF2 runs (docs/estimation.md has the equations).

Nominal state: attitude quaternion q (body → NED), velocity v and position p (NED), gyro bias bg,
accelerometer bias ba. Error state (15): δθ (body frame: q_true = q ⊗ Exp(δθ)), δv, δp, δbg, δba,
with covariance P.

Each tick the newest IMU sample (and the barometer and magnetometer samples of that instant) enters
a ring; the filter's own state lives EKF2_GPS_DELAY behind now, so it takes the ring's oldest
sample: predicts with it, fuses the barometer and magnetometer samples of that instant, and fuses
a GNSS fix that has just arrived, whose instant (arrival − its latency) is that horizon. The
estimate of now is the horizon's state carried forward through the ring's newer IMU samples (the
strapdown equations again, where EKF2's output predictor uses a complementary filter).

Measurements are fused one scalar at a time (no matrix inverse), each through its innovation gate
(test ratio = innovation² / (gate² · innovation variance) ≤ 1), the error injected into the nominal
state after each. All storage is the vehicle's auxiliary record (record.AUX's EKF section): no
allocation, explicit loops.
"""

from __future__ import annotations

from numba import njit

from quadsitl.core import quaternion as qt
from quadsitl.core.attitude import euler_from_quat_compiled
from quadsitl.core.record import (
    EK_BAX, EK_BGX, EK_GPS_TICK, EK_P0, EK_QW, EK_R0, EK_RING_IDX, EK_RING_N, EK_S0, EK_TR_HGT,
    EK_TR_MAG, EK_TR_POS, EK_TR_VEL, EK_VX, EK_X, EKF_N, EKF_RING, EKF_SLOT, EO_PSI,
    EO_QW, EO_X, F_ABIAS_INIT, F_ACC_B_NOISE, F_ACC_NOISE, F_ANG_INIT, F_BARO_GATE, F_BARO_NOISE,
    F_GBIAS_INIT, F_GPS_LAG, F_GPS_P_GATE, F_GPS_P_NOISE, F_GPS_V_GATE, F_GPS_V_NOISE, F_GYR_B_NOISE,
    F_GYR_NOISE, F_MAG_GATE, F_MAG_NOISE, K_G, SN_ACC_X, SN_BARO, SN_BARO_NEW, SN_GPS_NEW,
    SN_GPS_X, SN_GYR_X, SN_MAG_NEW, SN_MAG_X, SN_TICK,
)
from quadsitl.core.scalar import wrap_pi
from quadsitl.model.sensors import field_body

N = EKF_N
GPS_HEIGHT_SCALE = 1.5  # the GNSS height's noise, × EKF2_GPS_P_NOISE (docs/estimation.md)


@njit(cache=True)
def init(w, aux, q):
    """Start the filter at the true state of the row w with attitude q, zero biases and the
    initial uncertainties of the EKF2_*_INIT parameters (docs/estimation.md: the vehicle starts
    aligned); the ring empty."""
    for j in range(4):
        aux[EK_QW + j] = q[j]
        aux[EO_QW + j] = q[j]
    for j in range(3):
        aux[EK_VX + j] = w[3 + j]
        aux[EK_X + j] = w[j]
        aux[EK_BGX + j] = 0.0
        aux[EK_BAX + j] = 0.0
    for j in range(12):
        aux[EO_X + j] = w[j]
    for k in range(N * N):
        aux[EK_P0 + k] = 0.0
    sig = (aux[F_ANG_INIT], aux[F_GPS_V_NOISE], aux[F_GPS_P_NOISE], aux[F_GBIAS_INIT], aux[F_ABIAS_INIT])
    for i in range(N):
        aux[EK_P0 + i * N + i] = sig[i // 3] * sig[i // 3]
    aux[EK_RING_IDX] = 0.0
    aux[EK_RING_N] = 0.0
    aux[EK_GPS_TICK] = 0.0
    for k in range(4):
        aux[EK_TR_POS + k] = 0.0


@njit(cache=True, inline="always")
def _nominal(aux):
    q = (aux[EK_QW], aux[EK_QW + 1], aux[EK_QW + 2], aux[EK_QW + 3])
    v = (aux[EK_VX], aux[EK_VX + 1], aux[EK_VX + 2])
    p = (aux[EK_X], aux[EK_X + 1], aux[EK_X + 2])
    return q, v, p


@njit(cache=True, inline="always")
def _strapdown(q, v, p, dax, day, daz, dvx, dvy, dvz, g, dt):
    """One step of the nominal state with bias-corrected delta angle and delta velocity, in the
    order of the body's explicit-Euler step: p from the old v, v from the old attitude."""
    m = qt.matrix(q)
    a = qt.rotate(m, dvx, dvy, dvz)
    pn = (p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt)
    vn = (v[0] + a[0], v[1] + a[1], v[2] + a[2] + g * dt)
    qn = qt.normalised(qt.mul(q, qt.exp(dax, day, daz)))
    return qn, vn, pn


@njit(cache=True, inline="always")
def _av(aux, base, stride, om, m, ac):
    """A · e for the error-state dynamics matrix A and the 15-vector e = aux[base + stride·i]:
    δθ' = −ω × δθ − δbg, δv' = −R (a × δθ) − R δba, δp' = δv (the rest 0); returns its first nine."""
    t0, t1, t2 = aux[base], aux[base + stride], aux[base + 2 * stride]
    s = stride
    r0 = -(om[1] * t2 - om[2] * t1) - aux[base + 9 * s]
    r1 = -(om[2] * t0 - om[0] * t2) - aux[base + 10 * s]
    r2 = -(om[0] * t1 - om[1] * t0) - aux[base + 11 * s]
    cx = ac[1] * t2 - ac[2] * t1 + aux[base + 12 * s]
    cy = ac[2] * t0 - ac[0] * t2 + aux[base + 13 * s]
    cz = ac[0] * t1 - ac[1] * t0 + aux[base + 14 * s]
    rv = qt.rotate(m, cx, cy, cz)
    return (r0, r1, r2, -rv[0], -rv[1], -rv[2], aux[base + 3 * s], aux[base + 4 * s],
            aux[base + 5 * s])


@njit(cache=True)
def _predict(w, aux, dt, slot):
    """The delayed horizon one tick on, with the IMU sample of the ring's slot: the nominal state,
    then P = F P Fᵀ + Q with F = I + A·dt (A from the nominal state before the step)."""
    bg = (aux[EK_BGX], aux[EK_BGX + 1], aux[EK_BGX + 2])
    ba = (aux[EK_BAX], aux[EK_BAX + 1], aux[EK_BAX + 2])
    da = (aux[slot] - bg[0] * dt, aux[slot + 1] - bg[1] * dt, aux[slot + 2] - bg[2] * dt)
    dv = (aux[slot + 3] - ba[0] * dt, aux[slot + 4] - ba[1] * dt, aux[slot + 5] - ba[2] * dt)
    q, v, p = _nominal(aux)
    m = qt.matrix(q)
    om = (da[0] / dt, da[1] / dt, da[2] / dt)
    ac = (dv[0] / dt, dv[1] / dt, dv[2] / dt)
    qn, vn, pn = _strapdown(q, v, p, da[0], da[1], da[2], dv[0], dv[1], dv[2], w[K_G], dt)
    for j in range(4):
        aux[EK_QW + j] = qn[j]
    for j in range(3):
        aux[EK_VX + j] = vn[j]
        aux[EK_X + j] = pn[j]
    # S = F P, column by column; then P = S Fᵀ, row by row.
    for c in range(N):
        r = _av(aux, EK_P0 + c, N, om, m, ac)
        for i in range(N):
            aux[EK_S0 + i * N + c] = aux[EK_P0 + i * N + c] + (dt * r[i] if i < 9 else 0.0)
    for i in range(N):
        r = _av(aux, EK_S0 + i * N, 1, om, m, ac)
        for j in range(N):
            aux[EK_P0 + i * N + j] = aux[EK_S0 + i * N + j] + (dt * r[j] if j < 9 else 0.0)
    qd = ((aux[F_GYR_NOISE] * dt) ** 2, (aux[F_ACC_NOISE] * dt) ** 2, 0.0, (aux[F_GYR_B_NOISE] * dt) ** 2,
          (aux[F_ACC_B_NOISE] * dt) ** 2)
    for i in range(N):
        aux[EK_P0 + i * N + i] += qd[i // 3]
    _symmetrise(aux)


@njit(cache=True, inline="always")
def _symmetrise(aux):
    for i in range(N):
        for j in range(i + 1, N):
            a = 0.5 * (aux[EK_P0 + i * N + j] + aux[EK_P0 + j * N + i])
            aux[EK_P0 + i * N + j] = a
            aux[EK_P0 + j * N + i] = a


@njit(cache=True)
def fuse(aux, i0, h0, i1, h1, i2, h2, innov, r, gate):
    """Fuse one scalar measurement with H = h0·e_i0 + h1·e_i1 + h2·e_i2 (unused terms: h = 0),
    innovation innov (measured − predicted) and noise variance r, through the gate (in standard
    deviations). Returns the test ratio; fused only when it is ≤ 1."""
    ph = EK_S0  # scratch: P Hᵀ, then the gain
    for i in range(N):
        row = EK_P0 + i * N
        aux[ph + i] = h0 * aux[row + i0] + h1 * aux[row + i1] + h2 * aux[row + i2]
    s = h0 * aux[ph + i0] + h1 * aux[ph + i1] + h2 * aux[ph + i2] + r
    ratio = innov * innov / (gate * gate * s)
    if ratio > 1.0 or not s > 0.0:
        return ratio
    for i in range(N):
        for j in range(N):
            aux[EK_P0 + i * N + j] -= aux[ph + i] * aux[ph + j] / s
    _symmetrise(aux)
    k = innov / s
    _inject(aux, aux[ph] * k, aux[ph + 1] * k, aux[ph + 2] * k)
    for j in range(3):
        aux[EK_VX + j] += aux[ph + 3 + j] * k
        aux[EK_X + j] += aux[ph + 6 + j] * k
        aux[EK_BGX + j] += aux[ph + 9 + j] * k
        aux[EK_BAX + j] += aux[ph + 12 + j] * k
    return ratio


@njit(cache=True, inline="always")
def _inject(aux, dx, dy, dz):
    q = (aux[EK_QW], aux[EK_QW + 1], aux[EK_QW + 2], aux[EK_QW + 3])
    qn = qt.normalised(qt.mul(q, qt.exp(dx, dy, dz)))
    for j in range(4):
        aux[EK_QW + j] = qn[j]


@njit(cache=True, inline="always")
def _fuse_baro(w, aux, alt):
    """Barometric altitude above home: −z."""
    innov = alt + aux[EK_X + 2]
    aux[EK_TR_HGT] = fuse(aux, 8, -1.0, 0, 0.0, 0, 0.0, innov, aux[F_BARO_NOISE] ** 2, aux[F_BARO_GATE])


@njit(cache=True, inline="always")
def _fuse_mag(w, aux, slot):
    """The three field components in the body frame, one at a time: H_θ = [m̂]×, m̂ = R̂ᵀ m_ned."""
    worst = 0.0
    r = aux[F_MAG_NOISE] ** 2
    for j in range(3):
        q, _, _ = _nominal(aux)
        b = field_body(aux, qt.matrix(q))
        innov = aux[slot + 8 + j] - b[j]
        # Row j of the cross-product matrix [b]×.
        if j == 0:
            tr = fuse(aux, 1, -b[2], 2, b[1], 0, 0.0, innov, r, aux[F_MAG_GATE])
        elif j == 1:
            tr = fuse(aux, 0, b[2], 2, -b[0], 1, 0.0, innov, r, aux[F_MAG_GATE])
        else:
            tr = fuse(aux, 0, -b[1], 1, b[0], 2, 0.0, innov, r, aux[F_MAG_GATE])
        worst = max(worst, tr)
    aux[EK_TR_MAG] = worst


@njit(cache=True, inline="always")
def _fuse_gps(w, aux):
    """GNSS position (height at GPS_HEIGHT_SCALE × the horizontal noise) and velocity."""
    rp = aux[F_GPS_P_NOISE] ** 2
    rv = aux[F_GPS_V_NOISE] ** 2
    wp, wv = 0.0, 0.0
    for j in range(3):
        r = rp if j < 2 else rp * GPS_HEIGHT_SCALE ** 2
        innov = aux[SN_GPS_X + j] - aux[EK_X + j]
        wp = max(wp, fuse(aux, 6 + j, 1.0, 0, 0.0, 0, 0.0, innov, r, aux[F_GPS_P_GATE]))
    for j in range(3):
        innov = aux[SN_GPS_X + 3 + j] - aux[EK_VX + j]
        wv = max(wv, fuse(aux, 3 + j, 1.0, 0, 0.0, 0, 0.0, innov, rv, aux[F_GPS_V_GATE]))
    aux[EK_TR_POS] = wp
    aux[EK_TR_VEL] = wv
    if wp <= 1.0:  # the position passed its gate: the filter knows where it is
        aux[EK_GPS_TICK] = aux[SN_TICK]


@njit(cache=True, inline="always")
def estimate_now(aux):
    """The last estimate of now, the twelve states."""
    return (aux[EO_X], aux[EO_X + 1], aux[EO_X + 2], aux[EO_X + 3], aux[EO_X + 4], aux[EO_X + 5],
            aux[EO_X + 6], aux[EO_X + 7], aux[EO_X + 8], aux[EO_X + 9], aux[EO_X + 10], aux[EO_X + 11])


@njit(cache=True)
def step(w, aux, dt):
    """One tick of the filter, after the sensors have read the step just taken: take their samples
    into the ring, move the delayed horizon on (predict, fuse), and return the estimate of now as the
    twelve states (rates: the newest gyro sample less the bias)."""
    n = int(aux[EK_RING_N])
    idx = int(aux[EK_RING_IDX])
    slot = EK_R0 + EKF_SLOT * idx
    for j in range(3):
        aux[slot + j] = aux[SN_GYR_X + j] * dt
        aux[slot + 3 + j] = aux[SN_ACC_X + j] * dt
        aux[slot + 8 + j] = aux[SN_MAG_X + j]
    aux[slot + 6] = aux[SN_BARO]
    aux[slot + 7] = aux[SN_BARO_NEW]
    aux[slot + 11] = aux[SN_MAG_NEW]
    idx = (idx + 1) % EKF_RING
    n += 1
    lag = int(aux[F_GPS_LAG])
    if n > lag:
        old = EK_R0 + EKF_SLOT * ((idx - n) % EKF_RING)
        n -= 1
        _predict(w, aux, dt, old)
        if aux[old + 7] != 0.0:
            _fuse_baro(w, aux, aux[old + 6])
        if aux[old + 11] != 0.0:
            _fuse_mag(w, aux, old)
    if aux[SN_GPS_NEW] != 0.0:
        _fuse_gps(w, aux)
    aux[EK_RING_IDX] = idx
    aux[EK_RING_N] = n
    return _output(w, aux, dt, idx, n)


@njit(cache=True, inline="always")
def _output(w, aux, dt, idx, n):
    """The horizon's state carried through the ring's n newest samples to now."""
    q, v, p = _nominal(aux)
    bg = (aux[EK_BGX], aux[EK_BGX + 1], aux[EK_BGX + 2])
    ba = (aux[EK_BAX], aux[EK_BAX + 1], aux[EK_BAX + 2])
    for k in range(n):
        s = EK_R0 + EKF_SLOT * ((idx - n + k) % EKF_RING)
        q, v, p = _strapdown(q, v, p, aux[s] - bg[0] * dt, aux[s + 1] - bg[1] * dt,
                             aux[s + 2] - bg[2] * dt, aux[s + 3] - ba[0] * dt,
                             aux[s + 4] - ba[1] * dt, aux[s + 5] - ba[2] * dt, w[K_G], dt)
    phi, theta, psi = euler_from_quat_compiled(q[0], q[1], q[2], q[3])
    psi = aux[EO_PSI] + wrap_pi(psi - aux[EO_PSI])  # continuous, as the truth's
    xe = (p[0], p[1], p[2], v[0], v[1], v[2], phi, theta, psi, aux[SN_GYR_X] - bg[0],
          aux[SN_GYR_X + 1] - bg[1], aux[SN_GYR_X + 2] - bg[2])
    for j in range(12):
        aux[EO_X + j] = xe[j]
    for j in range(4):
        aux[EO_QW + j] = q[j]
    return xe
