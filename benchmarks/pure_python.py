"""The paper's scenario as a plain-Python scalar loop (floats and `math`), the speed baseline.

The same equations in the same operation order as quadsitl/core/kernel.py for the paper's setting
(ideal actuators, no outer loop, explicit Euler), with libm's sine and cosine (`math`), as a
plain-Python user would write it; the kernel's own (quadsitl/core/trig.py) agree with libm's to
within an ulp, so the final state agrees with the compiled kernel's to within 1e-12, which the
bench checks before it times anything. Not used by the product.
"""

from __future__ import annotations

import math

_TWO_PI = 2.0 * math.pi


def _wrap(a):
    return (a + math.pi) % _TWO_PI - math.pi


def paper_run(n_steps=200, dt=0.01, m=1.25, ixx=0.0232, iyy=0.0232, izz=0.0468, g=9.81,
              gains=(0.2, 0.0, 0.15, 0.2, 0.0, 0.15, 0.8, 0.0, 0.3, 10.0, 0.2, 0.0),
              mmax=math.inf, mzmax=math.inf, tilt_guard=math.radians(89.0)):
    """Fly the paper's scenario; returns the final 12-state as a tuple."""
    rp, ri, rd, pp, pi_, pd, yp, yi, yd, zp, zi, zd = gains
    x, y, z, vx, vy, vz, phi, th, psi, p, q, r = 0.0, 0.0, -5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    c_phi, c_th, c_psi, c_zd = math.radians(-10.0), math.radians(10.0), math.radians(10.0), 1.0
    i_r = i_p = i_y = i_z = 0.0
    e_p = e_y = e_z = 0.0
    for _ in range(n_steps):
        e = c_phi - phi
        i_r += e * dt
        m1 = min(max(rp * e + ri * i_r + rd * (0.0 - p), -mmax), mmax)
        e = c_th - th
        i_p += e * dt
        m2 = min(max(pp * e + pi_ * i_p + pd * (e - e_p) / dt, -mmax), mmax)
        e_p = e
        e = _wrap(c_psi - psi)
        i_y += e * dt
        m3 = min(max(yp * e + yi * i_y + yd * _wrap(e - e_y) / dt, -mzmax), mzmax)
        e_y = e
        e = c_zd - vz
        i_z += e * dt
        t = m * g - (zp * e + zi * i_z + zd * (e - e_z) / dt)
        e_z = e

        sph, cph = math.sin(phi), math.cos(phi)
        sth, cth = math.sin(th), math.cos(th)
        sps, cps = math.sin(psi), math.cos(psi)
        tth = sth / cth  # tan θ, as the kernel evaluates it
        sec = 1.0 / cth
        ax = -(1.0 / m) * (sps * sph + cps * sth * cph) * t
        ay = -(1.0 / m) * (-cps * sph + sps * sth * cph) * t
        az = -(1.0 / m) * cth * cph * t + g
        dphi = p + sph * tth * q + cph * tth * r
        dth = cph * q - sph * r
        dpsi = sph * sec * q + cph * sec * r
        dp = ((iyy - izz) / ixx) * q * r + m1 / ixx
        dq = ((izz - ixx) / iyy) * r * p + m2 / iyy
        dr = ((ixx - iyy) / izz) * p * q + m3 / izz
        n = (x + dt * vx, y + dt * vy, z + dt * vz, vx + dt * ax, vy + dt * ay, vz + dt * az,
             phi + dt * dphi, th + dt * dth, psi + dt * dpsi, p + dt * dp, q + dt * dq, r + dt * dr)
        if not all(math.isfinite(v) for v in n):
            break
        x, y, z, vx, vy, vz, phi, th, psi, p, q, r = n
        if abs(th) >= tilt_guard:
            break
        if z >= 0.0 and vz >= 0.0:
            z = vx = vy = vz = phi = th = p = q = r = 0.0
    return (x, y, z, vx, vy, vz, phi, th, psi, p, q, r)
