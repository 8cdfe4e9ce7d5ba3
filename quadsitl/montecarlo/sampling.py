"""Reproducible draws of the Table 2 uncertain parameters.

Samples are generated in fixed blocks of BLOCK samples. Block b comes from its own child stream of
the seed, `SeedSequence(seed).spawn(...)[b]` (built directly as `SeedSequence(seed, spawn_key=(b,))`),
so sample i depends only on (seed, distribution, i): a chunk [start, stop) regenerates just the blocks
it overlaps, and any split of 0..N into chunks, local or on a cluster, reproduces the same samples.

Distributions, for a parameter with nominal value v and half-width Δ (Table 2: ±10 % of the mass,
±0.01 on the arm length and on each inertia):
- uniform: v + Δ·u, u ~ U[−1, 1);
- normal:  v + Δ·z/3, z ~ N(0, 1) truncated to |z| ≤ 3 (σ = Δ/3; values stay in Table 2's range).
"""

from __future__ import annotations

import numpy as np

from quadsitl.core.params import PARAMS

UNCERTAIN = ("SIM_MASS", "SIM_ARM_L", "SIM_IXX", "SIM_IYY", "SIM_IZZ")
"""The Table 2 parameters that carry an uncertainty, in the order of the sample columns."""

DISTRIBUTIONS = ("uniform", "normal")
BLOCK = 1 << 14
TRUNCATE_SIGMA = 3.0


def ranges() -> dict[str, tuple[float, float, float]]:
    """name → (nominal, low, high) from the parameter declarations (Table 2)."""
    out = {}
    for name in UNCERTAIN:
        spec = PARAMS[name]
        kind, amount = spec.uncertainty
        half = amount * spec.default if kind == "relative" else amount
        out[name] = (spec.default, spec.default - half, spec.default + half)
    return out


def _block(seed: int, b: int, distribution: str) -> np.ndarray:
    """(BLOCK, 5) unit draws of block b, in [−1, 1]."""
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(b,))))
    if distribution == "uniform":
        return rng.uniform(-1.0, 1.0, size=(BLOCK, len(UNCERTAIN)))
    z = rng.standard_normal(size=(BLOCK, len(UNCERTAIN)))
    bad = np.abs(z) > TRUNCATE_SIGMA
    while bad.any():  # resample outside the truncation, in a fixed order: deterministic
        z[bad] = rng.standard_normal(int(bad.sum()))
        bad = np.abs(z) > TRUNCATE_SIGMA
    return z / TRUNCATE_SIGMA


def draw(seed: int, start: int, stop: int, distribution: str = "uniform") -> np.ndarray:
    """Parameter values of samples start..stop−1, shape (stop − start, 5), columns UNCERTAIN (SI)."""
    if distribution not in DISTRIBUTIONS:
        raise ValueError(f"distribution: unknown {distribution!r} (one of: {', '.join(DISTRIBUTIONS)})")
    if not 0 <= start <= stop:
        raise ValueError(f"bad sample range [{start}, {stop})")
    units = np.empty((stop - start, len(UNCERTAIN)))
    for b in range(start // BLOCK, (stop - 1) // BLOCK + 1 if stop > start else start // BLOCK):
        lo, hi = max(start, b * BLOCK), min(stop, (b + 1) * BLOCK)
        units[lo - start : hi - start] = _block(seed, b, distribution)[lo - b * BLOCK : hi - b * BLOCK]
    r = ranges()
    nominal = np.array([r[n][0] for n in UNCERTAIN])
    half = np.array([r[n][2] - r[n][0] for n in UNCERTAIN])
    return nominal + half * units
