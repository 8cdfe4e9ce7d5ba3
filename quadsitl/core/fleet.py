"""N vehicles as one batch: the Python face of the vehicle records and the compiled tick.

`Fleet` owns the (N × WIDTH) record array (and the auxiliary records, N × AUX_WIDTH, when a
vehicle needs one) and hands out named views of it; the SITL server, the
offline scenarios and the Monte-Carlo batches all step vehicles through this one class and the one
kernel behind it. N = 1 is one vehicle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from quadsitl.core import kernel
from quadsitl.core import record as rec
from quadsitl.core.attitude import quat_from_euler
from quadsitl.core.params import STATE_PARAMS, Config, ConfigError


_STATE_COLUMNS = tuple((rec.LAYOUT.index[spec.state], spec) for spec in STATE_PARAMS)


def write_params(row: np.ndarray, config: Config, dt: float) -> None:
    """Copy a Config into the parameter columns of one record row, as each parameter's declaration
    says (its column, and its conversion to SI units, radians or whole ticks)."""
    delay_steps = round(config.plant.motor_delay_s / dt)
    if delay_steps > rec.RING_LEN:
        raise ConfigError(
            f"SIM_MOT_DELAY: {config.plant.motor_delay_s} s is {delay_steps} steps of {dt} s; "
            f"at most {rec.RING_LEN} steps are modelled"
        )
    for col, spec in _STATE_COLUMNS:
        row[col] = spec.state_value(getattr(getattr(config, spec.group), spec.field), dt)


def attitude_from_euler(row: np.ndarray, aux: np.ndarray) -> None:
    """Set a vehicle's quaternion (the quaternion body's attitude, in its auxiliary record aux) from
    the row's Euler angles: what Python code that writes PHI, THETA, PSI does next, so that either
    body flies on from that attitude. A vehicle without an auxiliary record flies the Euler body."""
    if aux.shape[0]:
        aux[rec.ATTITUDE_Q] = quat_from_euler(row[rec.PHI], row[rec.THETA], row[rec.PSI])


def needs_aux(ws: np.ndarray) -> bool:
    """Whether any of the rows ws (N × WIDTH, parameters written) uses state of the auxiliary record:
    a parameter column of record.AUX_USERS is non-zero."""
    return bool((ws[:, list(rec.AUX_USERS)] != 0.0).any())


def aux_records(ws: np.ndarray) -> np.ndarray:
    """Auxiliary records for the rows ws, primed from what each row holds now: the delay ring with
    the rotor speeds (so that switching a delay on does not drop the motors), the quaternion with
    the Euler angles."""
    auxs = np.zeros((ws.shape[0], rec.AUX_WIDTH))
    auxs[:, rec.RING_0 : rec.RING_IDX] = np.tile(ws[:, rec.MOTOR], (1, rec.RING_LEN))
    for w, aux in zip(ws, auxs):
        attitude_from_euler(w, aux)
    return auxs


class Fleet:
    """A batch of vehicles stepped together at a fixed dt with one integrator."""

    def __init__(
        self,
        config: Config | Sequence[Config] = Config(),
        n: int | None = None,
        dt: float = 0.01,
        integrator: str = "euler",
    ) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt: must be a positive number of seconds, got {dt!r}")
        if integrator not in kernel.INTEGRATORS:
            raise ConfigError(
                f"integrator: unknown {integrator!r} (one of: {', '.join(kernel.INTEGRATORS)})"
            )
        configs = [config] if isinstance(config, Config) else list(config)
        if n is None:
            n = len(configs)
        if len(configs) == 1:
            configs = configs * n
        if len(configs) != n:
            raise ValueError(f"{len(configs)} configs for {n} vehicles")
        self.dt = float(dt)
        self.integrator = integrator
        self._integrator_id = kernel.INTEGRATORS[integrator]
        self.ws = np.zeros((n, rec.WIDTH))
        self.configs: list[Config] = []
        for i, c in enumerate(configs):
            write_params(self.ws[i], c, self.dt)
            self.configs.append(c)
        # The auxiliary records (record.AUX), only if some vehicle needs one.
        self.aux = aux_records(self.ws) if needs_aux(self.ws) else np.zeros((n, 0))

    def __len__(self) -> int:
        return self.ws.shape[0]

    # --- views (writable, no copies) -------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """(N, 12): x, y, z, vx, vy, vz, phi, theta, psi, p, q, r."""
        return self.ws[:, rec.STATE]

    def status(self, i: int = 0) -> int:
        return int(self.ws[i, rec.S_STATUS])

    def landed(self, i: int = 0) -> bool:
        return bool(self.ws[i, rec.S_LANDED])

    def armed(self, i: int = 0) -> bool:
        return bool(self.ws[i, rec.S_ARMED])

    def rotor_speeds(self, i: int = 0) -> np.ndarray:
        return self.ws[i, rec.W_1 : rec.W_1 + 4]

    # --- set-up ----------------------------------------------------------------------------
    def set_config(self, i: int, config: Config) -> None:
        """Replace vehicle i's parameters; they take effect at the next tick."""
        if config.plant.body and not self.configs[i].plant.body:
            attitude_from_euler(self.ws[i], self.aux[i])  # the Euler body left it behind
        write_params(self.ws[i], config, self.dt)
        self.configs[i] = config
        if self.aux.shape[1] == 0 and needs_aux(self.ws[i : i + 1]):
            self.aux = aux_records(self.ws)  # the first to need one: every vehicle gets one

    def set_param(self, i: int, name: str, value: float) -> Config:
        """Change one MAVLink-named parameter of vehicle i (validated; ConfigError if refused)."""
        config = self.configs[i].replace_param(name, value)
        self.set_config(i, config)
        return config

    def reset(self, i: int, state: Sequence[float] | None = None, armed: bool | None = None) -> None:
        """Put vehicle i back to a state (default: resting at the origin) with fresh controller
        and motor memory and status ok, keeping its parameters."""
        w = self.ws[i]
        keep_armed = w[rec.S_ARMED] if armed is None else float(armed)
        w[rec.STATE] = 0.0 if state is None else np.asarray(state, dtype=float)
        aux = self.aux[i]
        aux[:] = 0.0
        attitude_from_euler(w, aux)
        w[rec.MEMORY] = 0.0
        w[rec.COMMANDS] = 0.0
        w[rec.OUTPUTS] = 0.0
        w[rec.MOTOR] = 0.0
        w[rec.S_STATUS] = rec.STATUS_OK
        w[rec.S_ARMED] = keep_armed
        w[rec.S_LANDED] = 1.0 if (w[rec.Z] >= 0.0 and w[rec.VZ] >= 0.0) else 0.0
        # Hold where it is: references equal to the state, thrust for hover on the ż loop.
        w[rec.C_PHI] = w[rec.PHI]
        w[rec.C_THETA] = w[rec.THETA]
        w[rec.C_PSI] = w[rec.PSI]
        if keep_armed and not w[rec.S_LANDED]:
            hover = math.sqrt(self.configs[i].plant.mass_kg * self.configs[i].plant.gravity_m_s2
                              / (4 * self.configs[i].plant.kt))
            w[rec.MOTOR] = hover
            if aux.shape[0]:
                aux[rec.RING_0 : rec.RING_IDX] = hover

    def arm(self, i: int, armed: bool = True) -> None:
        self.ws[i, rec.S_ARMED] = 1.0 if armed else 0.0

    # --- stepping --------------------------------------------------------------------------
    def step(self, n_steps: int = 1) -> None:
        kernel.step(self.ws, self.aux, self.dt, self._integrator_id, n_steps)

    def record(self, n_steps: int, cols: Sequence[int]) -> np.ndarray:
        """Step n_steps, returning (n_steps + 1, N, len(cols)): the columns before the first tick,
        then after each tick."""
        cols_arr = np.asarray(cols, dtype=np.int64)
        out = np.empty((n_steps + 1, len(self), len(cols_arr)))
        kernel.record(self.ws, self.aux, self.dt, self._integrator_id, n_steps, cols_arr, out)
        return out
