"""Reproducible draws of sampled parameters: Table 2's uncertain ones, or any a study file names.

Samples are generated in fixed blocks of BLOCK samples. Block b comes from its own child stream of
the seed, `SeedSequence(seed).spawn(...)[b]` (built directly as `SeedSequence(seed, spawn_key=(b,))`),
so sample i depends only on (seed, the distributions, i): a chunk [start, stop) regenerates just the
blocks it overlaps, and any split of 0..N into chunks, local or on a cluster, reproduces the same
samples. Within a block the uniform parameters are drawn first, as one (BLOCK × their number)
array, then the normal ones likewise, each in the order given.

Each parameter is `centre + half · u`, with u in [−1, 1]:
- uniform: u ~ U[−1, 1);
- normal: u = z / truncate, z ~ N(0, 1) truncated to |z| ≤ truncate (resampled), so σ = half /
  truncate.
Table 2's distributions (`montecarlo paper`), for a parameter with nominal value v and half-width Δ
(±10 % of the mass, ±0.01 on the arm length and on each inertia): uniform v + Δ·u; normal with
σ = Δ/3, truncated at 3σ (values stay in Table 2's range).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadsitl.core.params import PARAMS

UNCERTAIN = ("SIM_MASS", "SIM_ARM_L", "SIM_IXX", "SIM_IYY", "SIM_IZZ")
"""The Table 2 parameters that carry an uncertainty, in the order of the sample columns."""

DISTRIBUTIONS = ("uniform", "normal")
BLOCK = 1 << 14
TRUNCATE_SIGMA = 3.0


@dataclass(frozen=True)
class Sampled:
    """One sampled parameter: value = centre + half · u (see the module docstring)."""

    name: str
    distribution: str  # "uniform" or "normal"
    centre: float
    half: float
    low: float  # the values' bounds, as given
    high: float
    truncate: float = TRUNCATE_SIGMA  # normal: |z| ≤ truncate
    described: tuple[tuple[str, object], ...] = ()  # how a study file gave it, for the summary


def declared_range(name: str, nominal: float | None = None) -> tuple[float, float, float]:
    """(nominal, low, high) of a parameter's declared uncertainty (Table 2) about nominal (default:
    the declared default)."""
    spec = PARAMS[name]
    v = spec.default if nominal is None else nominal
    kind, amount = spec.uncertainty
    half = amount * v if kind == "relative" else amount
    return v, v - half, v + half


def table2(name: str, distribution: str = "uniform", nominal: float | None = None) -> Sampled:
    """A parameter over its declared uncertainty, uniform or normal with σ = half-range / 3."""
    v, low, high = declared_range(name, nominal)
    return Sampled(name, distribution, v, high - v, low, high)


def ranges() -> dict[str, tuple[float, float, float]]:
    """name → (nominal, low, high) from the parameter declarations (Table 2)."""
    return {name: declared_range(name) for name in UNCERTAIN}


def _block(seed: int, b: int, sampled: tuple[Sampled, ...]) -> np.ndarray:
    """(BLOCK, len(sampled)) unit draws u of block b, in [−1, 1]."""
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(b,))))
    units = np.empty((BLOCK, len(sampled)))
    uniform = [j for j, s in enumerate(sampled) if s.distribution == "uniform"]
    normal = [j for j, s in enumerate(sampled) if s.distribution == "normal"]
    if uniform:
        units[:, uniform] = rng.uniform(-1.0, 1.0, size=(BLOCK, len(uniform)))
    if normal:
        limit = np.array([sampled[j].truncate for j in normal])
        z = rng.standard_normal(size=(BLOCK, len(normal)))
        bad = np.abs(z) > limit
        while bad.any():  # resample outside the truncation, in a fixed order: deterministic
            z[bad] = rng.standard_normal(int(bad.sum()))
            bad = np.abs(z) > limit
        units[:, normal] = z / limit
    return units


def draw_sampled(seed: int, sampled: tuple[Sampled, ...], start: int, stop: int) -> np.ndarray:
    """Values of samples start..stop−1, shape (stop − start, len(sampled)), in the parameters'
    units (not yet converted to the record's)."""
    if not 0 <= start <= stop:
        raise ValueError(f"bad sample range [{start}, {stop})")
    units = np.empty((stop - start, len(sampled)))
    for b in range(start // BLOCK, (stop - 1) // BLOCK + 1 if stop > start else start // BLOCK):
        lo, hi = max(start, b * BLOCK), min(stop, (b + 1) * BLOCK)
        units[lo - start : hi - start] = _block(seed, b, sampled)[lo - b * BLOCK : hi - b * BLOCK]
    centre = np.array([s.centre for s in sampled])
    half = np.array([s.half for s in sampled])
    return centre + half * units


def paper_sampled(distribution: str = "uniform") -> tuple[Sampled, ...]:
    """Table 2's five uncertain parameters, all with one distribution."""
    if distribution not in DISTRIBUTIONS:
        raise ValueError(f"distribution: unknown {distribution!r} (one of: {', '.join(DISTRIBUTIONS)})")
    return tuple(table2(name, distribution) for name in UNCERTAIN)


def draw(seed: int, start: int, stop: int, distribution: str = "uniform") -> np.ndarray:
    """Table 2's parameters of samples start..stop−1, shape (stop − start, 5), columns UNCERTAIN."""
    return draw_sampled(seed, paper_sampled(distribution), start, stop)
