"""The environment stage, first in the tick: the wind the vehicle flies in (docs/environment.md).

wind = steady (SIM_WIND_SPD, SIM_WIND_DIR from, SIM_WIND_DIR_Z; a change takes effect over
SIM_WIND_TC, as ArduPilot SITL filters it; its speed varies with height as SIM_WIND_T says) +
turbulence (SIM_TURB_MODEL 0: ArduPilot SITL's SIM_WIND_TURB; 1: Dryden, MIL-F-8785C low altitude)
+ a 1-cosine gust (SIM_GUST_*). The stage keeps
its memory in the auxiliary record's ENV section; its noise comes from core/streams.py, one stream
per model keyed by (SIM_WIND_SEED, vehicle, stage), draw numbers by tick, so a vehicle's air does not
depend on the batch it flies in."""

from __future__ import annotations

import math

from numba import njit

from quadsitl.core import streams
from quadsitl.core.record import (
    ENV_DU, ENV_DV, ENV_DV2, ENV_DW, ENV_DW2, ENV_GUST_T, ENV_SD, ENV_SE, ENV_SN, ENV_TH, ENV_TICK,
    ENV_TV, VEHICLE, K_GUST_DIR, K_GUST_SPD, K_GUST_T, K_TURB_MODEL, K_WIND_DIR, K_WIND_DIR_Z, K_WIND_SEED, K_WIND_SPD,
    K_WIND_T, K_WIND_T_ALT, K_WIND_T_COEF, K_WIND_TC, K_WIND_TURB, VX, VY, VZ, Z,
)

# ArduPilot SITL's turbulence is a low-pass of white noise with coefficient 0.98 per physics step
# at its 1200 Hz multicopter rate: in continuous time a first-order process of this correlation time,
# discretised exactly here at any dt.
AP_TURB_TAU_S = -1.0 / (1200.0 * math.log(0.98))  # ≈ 0.041 s
WIND_TC_MIN_S = 0.1  # ArduPilot's floor on SIM_WIND_TC
DRYDEN_V_MIN = 2.0  # m/s: the speed through the air the Dryden scales are divided by, at least
FT = 0.3048
DRYDEN_H_MIN_FT, DRYDEN_H_MAX_FT = 10.0, 1000.0  # MIL-F-8785C's low-altitude model holds between

STAGE_AP_TURB = streams.stage_id("environment.ardupilot_turbulence")
STAGE_AP_AZIMUTH = streams.stage_id("environment.ardupilot_turbulence_azimuth")
STAGE_DRYDEN = streams.stage_id("environment.dryden")


@njit(cache=True, inline="always")
def _direction(aux):
    """The unit vector the set wind blows along, NED: ArduPilot's (cos d·cos dz, sin d·cos dz,
    sin dz), negated (d the direction it comes from)."""
    d = aux[K_WIND_DIR]
    dz = aux[K_WIND_DIR_Z]
    return -math.cos(d) * math.cos(dz), -math.sin(d) * math.cos(dz), -math.sin(dz)


@njit(cache=True, inline="always")
def steady_target(w, aux):
    """The steady wind the parameters set, as the air's NED velocity."""
    spd = w[K_WIND_SPD]
    n, e, d = _direction(aux)
    return spd * n, spd * e, spd * d


@njit(cache=True, inline="always")
def profile_speed(speed, height, kind, alt, coef):
    """ArduPilot SITL's SIM_WIND_T: the steady wind's speed at this height above home (its baro
    altitude), from the speed set: 0 scaled by √(h/alt) below alt, 1 unchanged, 2 plus
    (h − alt)·coef; never negative."""
    if kind == 0.0:
        if height < alt:
            speed *= math.sqrt(max(height / alt, 0.0))
    elif kind == 2.0:
        speed += (height - alt) * coef
    return max(speed, 0.0)


@njit(cache=True, inline="always")
def _profiled(aux, sn, se, sd, height):
    """The filtered steady wind (sn, se, sd) with its speed at this height (SIM_WIND_T); along the
    set direction where the filtered wind is still."""
    kind = aux[K_WIND_T]
    if kind == 1.0:
        return sn, se, sd
    m = math.sqrt(sn * sn + se * se + sd * sd)
    s = profile_speed(m, height, kind, aux[K_WIND_T_ALT], aux[K_WIND_T_COEF])
    if m > 0.0:
        return sn * s / m, se * s / m, sd * s / m
    n, e, d = _direction(aux)
    return s * n, s * e, s * d


@njit(cache=True, inline="always")
def _markov(x, a, sigma, n):
    """One exact step of a first-order Gauss-Markov process of standard deviation sigma and
    step correlation a = e^(−dt/τ), driven by the standard normal draw n."""
    return a * x + sigma * math.sqrt(1.0 - a * a) * n


@njit(cache=True, inline="always")
def _ardupilot_turbulence(w, aux, dt, tick):
    """ArduPilot SITL's SIM_WIND_TURB: a horizontal and a vertical speed, each of standard
    deviation SIM_WIND_TURB, the horizontal one along a random azimuth drawn every tick."""
    sigma = w[K_WIND_TURB]
    if sigma <= 0.0:
        return 0.0, 0.0, 0.0
    seed = int(aux[K_WIND_SEED])
    vehicle = int(aux[VEHICLE])
    k = streams.key(seed, vehicle, STAGE_AP_TURB)
    a = math.exp(-dt / AP_TURB_TAU_S)
    th = _markov(aux[ENV_TH], a, sigma, streams.normal(k, 2 * tick))
    tv = _markov(aux[ENV_TV], a, sigma, streams.normal(k, 2 * tick + 1))
    aux[ENV_TH] = th
    aux[ENV_TV] = tv
    az = 2.0 * math.pi * streams.uniform(streams.key(seed, vehicle, STAGE_AP_AZIMUTH), tick)
    return math.cos(az) * th, math.sin(az) * th, tv


@njit(cache=True, inline="always")
def dryden_scales(height_m, w20):
    """MIL-F-8785C low altitude: (σ_u, σ_w, L_u, L_w) in m/s and m at height_m above the ground,
    for the wind w20 at 20 ft; σ_v = σ_u, L_v = L_u. The height is held within 10–1000 ft."""
    h = min(max(height_m / FT, DRYDEN_H_MIN_FT), DRYDEN_H_MAX_FT)
    d = 0.177 + 0.000823 * h
    sigma_w = 0.1 * w20
    return sigma_w / d**0.4, sigma_w, h / d**1.2 * FT, h * FT


# The Dryden v and w shaping, (1 + √3·s)/(1 + s)² in time measured in correlation times L/V, as
# the state x1'' + 2·x1' + x1 = white noise of unit intensity with output y = x1 + √3·x1' (state
# x = (x1, x1')): its stationary covariance is I/4 and its output's variance 1, so σ·y has the
# Dryden intensity whatever the step. SERIES_H: below this step the noise's covariance integrals
# are summed as series (their closed forms cancel to nothing there), SERIES_TERMS of them.
SQRT3 = math.sqrt(3.0)
SERIES_H = 0.5
SERIES_TERMS = 24


@njit(cache=True, inline="always")
def _moment(n, h):
    """∫₀ʰ sⁿ·e^(−2s) ds for n = 0, 1, 2."""
    if h < SERIES_H:
        total = 0.0
        term = 1.0  # (−2)^k / k!
        for k in range(SERIES_TERMS):
            total += term * h ** (n + k + 1) / (n + k + 1)
            term *= -2.0 / (k + 1)
        return total
    e = math.exp(-2.0 * h)
    if n == 0:
        return 0.5 * (1.0 - e)
    if n == 1:
        return 0.25 - e * (0.5 * h + 0.25)
    return 0.25 - e * (0.5 * h * h + 0.5 * h + 0.25)


@njit(cache=True, inline="always")
def dryden2_step(x1, x2, h, n1, n2):
    """One exact step of the normalised second-order Dryden shaping over h correlation times,
    driven by the standard normal draws n1, n2: the state moves by e^(Ah) (A = [[0, 1], [−1, −2]],
    a double pole at −1: e^(Ah) = e^(−h)·((1 + h)·I + h·A)) and gains the integrated noise of
    covariance Q = ∫₀ʰ e^(As)·B·Bᵀ·e^(Aᵀs) ds (B = (0, 1); e^(As)·B = e^(−s)·(s, 1 − s)), drawn
    through Q's Cholesky factor. Returns the new state."""
    e = math.exp(-h)
    y1 = e * ((1.0 + h) * x1 + h * x2)
    y2 = e * (-h * x1 + (1.0 - h) * x2)
    i0, i1, i2 = _moment(0, h), _moment(1, h), _moment(2, h)
    q11 = i2
    q12 = i1 - i2
    q22 = i0 - 2.0 * i1 + i2
    l11 = math.sqrt(max(q11, 0.0))
    l21 = q12 / l11 if l11 > 0.0 else 0.0
    l22 = math.sqrt(max(q22 - l21 * l21, 0.0))
    return y1 + l11 * n1, y2 + l21 * n1 + l22 * n2


@njit(cache=True, inline="always")
def _dryden(w, aux, dt, tick, x, sn, se):
    """Dryden turbulence along the mean wind (u), across it (v) and down (w), MIL-F-8785C's forms:
    u first-order, H_u = σ_u·√(2L_u/πV)/(1 + (L_u/V)·s); v and w second-order,
    H = σ·√(L/πV)·(1 + √3·(L/V)·s)/(1 + (L/V)·s)², each discretised exactly over the tick at the
    correlation time L/V of now (v and w in normalised states, ENV_DV/ENV_DV2, ENV_DW/ENV_DW2)."""
    w20 = w[K_WIND_SPD]
    if w20 <= 0.0:
        return 0.0, 0.0, 0.0
    su, sw, lu, lw = dryden_scales(-x[Z], w20)
    ux = x[VX] - sn
    uy = x[VY] - se
    v = max(math.sqrt(ux * ux + uy * uy + x[VZ] * x[VZ]), DRYDEN_V_MIN)
    k = streams.key(int(aux[K_WIND_SEED]), int(aux[VEHICLE]), STAGE_DRYDEN)
    du = _markov(aux[ENV_DU], math.exp(-dt * v / lu), su, streams.normal(k, 5 * tick))
    v1, v2 = dryden2_step(aux[ENV_DV], aux[ENV_DV2], dt * v / lu, streams.normal(k, 5 * tick + 1),
                          streams.normal(k, 5 * tick + 2))
    w1, w2 = dryden2_step(aux[ENV_DW], aux[ENV_DW2], dt * v / lw, streams.normal(k, 5 * tick + 3),
                          streams.normal(k, 5 * tick + 4))
    aux[ENV_DU] = du
    aux[ENV_DV] = v1
    aux[ENV_DV2] = v2
    aux[ENV_DW] = w1
    aux[ENV_DW2] = w2
    dv = su * (v1 + SQRT3 * v2)
    dw = sw * (w1 + SQRT3 * w2)
    m = math.sqrt(sn * sn + se * se)
    c, s = (sn / m, se / m) if m > 0.0 else (1.0, 0.0)
    return c * du - s * dv, s * du + c * dv, dw


@njit(cache=True, inline="always")
def _gust(w, aux, dt):
    """The 1-cosine gust, ½·A·(1 − cos 2πt/T) for 0 ≤ t ≤ T since it started, from SIM_GUST_DIR."""
    t = aux[ENV_GUST_T]
    aux[ENV_GUST_T] = t + dt
    amp = w[K_GUST_SPD]
    dur = aux[K_GUST_T]
    if amp <= 0.0 or t > dur:
        return 0.0, 0.0
    g = 0.5 * amp * (1.0 - math.cos(2.0 * math.pi * t / dur))
    d = aux[K_GUST_DIR]
    return -g * math.cos(d), -g * math.sin(d)


# Called, not inlined: inlined, this stage's code was compiled into every copy of the tick's loop
# (the kernel's entry points each hold two), which made the first start's compilation ≈ 10× longer;
# the call costs a few ns on vehicles that run this stage.
@njit(cache=True)
def wind(w, aux, dt, x, landed):
    """The wind (the air's NED velocity) over the tick from state x, and the stage's memory moved on
    in aux. No turbulence on the ground (as ArduPilot SITL)."""
    tn, te, td = steady_target(w, aux)
    a = 1.0 - math.exp(-dt / max(aux[K_WIND_TC], WIND_TC_MIN_S))
    sn = aux[ENV_SN] + a * (tn - aux[ENV_SN])
    se = aux[ENV_SE] + a * (te - aux[ENV_SE])
    sd = aux[ENV_SD] + a * (td - aux[ENV_SD])
    aux[ENV_SN] = sn
    aux[ENV_SE] = se
    aux[ENV_SD] = sd
    sn, se, sd = _profiled(aux, sn, se, sd, -x[Z])
    tick = int(aux[ENV_TICK])
    aux[ENV_TICK] = tick + 1
    tn = te = td = 0.0
    if not landed:
        if aux[K_TURB_MODEL] == 0.0:
            tn, te, td = _ardupilot_turbulence(w, aux, dt, tick)
        else:
            tn, te, td = _dryden(w, aux, dt, tick, x, sn, se)
    gn, ge = _gust(w, aux, dt)
    return sn + tn + gn, se + te + ge, sd + td


@njit(cache=True, inline="always")
def airspeed(x, wind):
    """The speed through the air, |v − v_wind| (what a simulated airspeed sensor measures)."""
    ux = x[VX] - wind[0]
    uy = x[VY] - wind[1]
    uz = x[VZ] - wind[2]
    return math.sqrt(ux * ux + uy * uy + uz * uz)
