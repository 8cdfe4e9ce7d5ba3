"""An independent plain-Python implementation of the paper's scenario, written from the paper's
section 2.4 equations and section 3 laws (docs/conventions.md), sharing no code with quadsitl but its
sine and cosine (quadsitl/core/trig.py, which tests/test_trig.py checks against libm).

The product's compiled kernel must agree with it; if both were written from the paper correctly they
agree bit for bit, because both evaluate the same expressions in the same order.
"""

import math

from quadsitl.core.trig import sincos


def paper_reference(n_steps=200, dt=0.01, m=1.25, ixx=0.0232, iyy=0.0232, izz=0.0468, g=9.81,
                    gains=((0.2, 0.0, 0.15), (0.2, 0.0, 0.15), (0.8, 0.0, 0.3), (10.0, 0.2, 0.0)),
                    cmd=(-10.0, 10.0, 10.0, 1.0), x0=(0, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0, 0)):
    (rp, ri, rd), (pp, pi_, pd), (yp, yi, yd), (zp, zi, zd) = gains
    phc, thc, psc = (math.radians(a) for a in cmd[:3])
    zdc = cmd[3]
    s = [float(v) for v in x0]
    out = [tuple(s)]
    i_r = i_p = i_y = i_z = 0.0
    ep_prev = ey_prev = ez_prev = 0.0
    for _ in range(n_steps):
        X, Y, Z, vx, vy, vz, ph, th, ps, p, q, r = s
        # controller on state k
        e = phc - ph
        i_r += e * dt
        M1 = rp * e + ri * i_r + rd * (0.0 - p)
        e = thc - th
        i_p += e * dt
        M2 = pp * e + pi_ * i_p + pd * (e - ep_prev) / dt
        ep_prev = e
        e = (psc - ps + math.pi) % (2 * math.pi) - math.pi
        i_y += e * dt
        M3 = yp * e + yi * i_y + yd * ((e - ey_prev + math.pi) % (2 * math.pi) - math.pi) / dt
        ey_prev = e
        e = zdc - vz
        i_z += e * dt
        T = m * g - (zp * e + zi * i_z + zd * (e - ez_prev) / dt)
        ez_prev = e
        # plant derivatives at state k
        sph, cph = sincos(ph)
        sth, cth = sincos(th)
        sps, cps = sincos(ps)
        tth = sth / cth  # tan θ, as the kernel evaluates it
        sec = 1.0 / cth
        d = (
            vx, vy, vz,
            -(1.0 / m) * (sps * sph + cps * sth * cph) * T,
            -(1.0 / m) * (-cps * sph + sps * sth * cph) * T,
            -(1.0 / m) * cth * cph * T + g,
            p + sph * tth * q + cph * tth * r,
            cph * q - sph * r,
            sph * sec * q + cph * sec * r,
            ((iyy - izz) / ixx) * q * r + M1 / ixx,
            ((izz - ixx) / iyy) * r * p + M2 / iyy,
            ((ixx - iyy) / izz) * p * q + M3 / izz,
        )
        s = [a + dt * b for a, b in zip(s, d)]
        out.append(tuple(s))
    return out
