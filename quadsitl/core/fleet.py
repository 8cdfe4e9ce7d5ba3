"""N vehicles as one batch: the Python face of the vehicle records and the compiled tick.

`Fleet` owns the (N × WIDTH) record array (and the auxiliary records, N × AUX_WIDTH, when a
vehicle needs one) and hands out named views of it; the SITL server, the
offline scenarios and the Monte-Carlo batches all step vehicles through this one class and the one
kernel behind it. N = 1 is one vehicle.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from quadsitl.core import kernel
from quadsitl.core import record as rec
from quadsitl.core.attitude import quat_from_euler
from quadsitl.core.params import AUX_PARAMS, STATE_PARAMS, Config, ConfigError
from quadsitl.estimation import ekf
from quadsitl.model import sensors


_STATE_COLUMNS = tuple((rec.LAYOUT.index[spec.state], spec) for spec in STATE_PARAMS)
_AUX_COLUMNS = tuple((rec.AUX.index[spec.state], spec) for spec in AUX_PARAMS)


def write_params(row: np.ndarray, config: Config, dt: float) -> None:
    """Copy a Config into the parameter columns of one record row, as each parameter's declaration
    says (its column, and its conversion to SI units, radians or whole ticks)."""
    delay_steps = round(config.plant.motor_delay_s / dt)
    if delay_steps > rec.RING_LEN:
        raise ConfigError(
            f"SIM_MOT_DELAY: {config.plant.motor_delay_s} s is {delay_steps} steps of {dt} s; "
            f"at most {rec.RING_LEN} steps are modelled"
        )
    if config.sensors.enabled:
        _check_sensors(config, dt)
    for col, spec in _STATE_COLUMNS:
        row[col] = spec.state_value(getattr(getattr(config, spec.group), spec.field), dt)


def write_aux_params(aux: np.ndarray, config: Config, dt: float) -> None:
    """Copy a Config's parameters of the auxiliary record (the sensors', the filter's) into one
    vehicle's auxiliary record, if it has one."""
    if aux.shape[0]:
        for col, spec in _AUX_COLUMNS:
            aux[col] = spec.state_value(getattr(getattr(config, spec.group), spec.field), dt)


def _check_sensors(config: Config, dt: float) -> None:
    """The filter's horizon and the GNSS fixes in flight fit the auxiliary record's buffers."""
    lag = round(config.estimator.gps_delay_ms / 1000.0 / dt)
    if lag >= rec.EKF_RING:
        raise ConfigError(f"EKF2_GPS_DELAY: {config.estimator.gps_delay_ms} ms is {lag} steps of "
                          f"{dt} s; at most {rec.EKF_RING - 1} steps are modelled")
    s = config.sensors
    if s.gps_delay_s * s.gps_rate >= rec.GPS_SLOTS - 1:
        raise ConfigError(f"SIM_GPS_DELAY: {s.gps_delay_s} s at SIM_GPS_RATE {s.gps_rate:g} Hz puts "
                          f"more than {rec.GPS_SLOTS - 2} fixes in flight")


def attitude_from_euler(row: np.ndarray, aux: np.ndarray) -> None:
    """Set a vehicle's quaternion (the quaternion body's attitude, in its auxiliary record aux) from
    the row's Euler angles: what Python code that writes PHI, THETA, PSI does next, so that either
    body flies on from that attitude. A vehicle without an auxiliary record flies the Euler body."""
    if aux.shape[0]:
        aux[rec.ATTITUDE_Q] = quat_from_euler(row[rec.PHI], row[rec.THETA], row[rec.PSI])


SETTLE_S = 10.0
"""How long the filter runs on a vehicle held at its start before it flies (start_sensors)."""


def start_sensors(row: np.ndarray, aux: np.ndarray, vehicle: int, dt: float) -> None:
    """Power the sensors and the filter of a vehicle on (SIM_SENSORS 1): its number (the key of its
    random streams), fresh turn-on biases, the filter started at the state of now and run for
    SETTLE_S with the vehicle held there — as a vehicle stands before it flies — so that it starts
    converged (docs/estimation.md, "Start")."""
    if not aux.shape[0]:
        return
    aux[rec.SENSORS] = 0.0
    aux[rec.VEHICLE] = vehicle
    sensors.turn_on(row, aux)
    q = aux[rec.ATTITUDE_Q] if row[rec.K_BODY] else quat_from_euler(row[rec.PHI], row[rec.THETA],
                                                                    row[rec.PSI])
    ekf.init(row, aux, (float(q[0]), float(q[1]), float(q[2]), float(q[3])))
    if row[rec.K_SENSORS]:
        kernel.settle(row, aux, dt, round(SETTLE_S / dt))
        # Held at rest while it settled: a vehicle that starts moving starts with the filter
        # knowing its velocity.
        aux[rec.EK_VX : rec.EK_VX + 3] = row[rec.VX : rec.VX + 3]
        aux[rec.EO_VX : rec.EO_VX + 3] = row[rec.VX : rec.VX + 3]


def needs_aux(ws: np.ndarray) -> bool:
    """Whether any of the rows ws (N × WIDTH, parameters written) uses state of the auxiliary record:
    a parameter column of record.AUX_USERS is non-zero."""
    return bool((ws[:, list(rec.AUX_USERS)] != 0.0).any())


def aux_records(ws: np.ndarray, configs: Sequence[Config], dt: float, first: int = 0,
                values: Mapping[int, np.ndarray] | None = None) -> np.ndarray:
    """Auxiliary records for the rows ws (vehicles first, first + 1, … of configs, one per row or
    one for all), primed from what each row holds now: the parameters of the auxiliary record
    (values: columns of it given per row, in the record's units, written over the configs': a
    Monte-Carlo's sampled parameters), the delay ring with the rotor speeds (so that switching a
    delay on does not drop the motors), the quaternion with the Euler angles, the sensors and the
    filter started (from those parameters); row k is vehicle first + k (the key of its
    environment's and sensors' random streams)."""
    auxs = np.zeros((ws.shape[0], rec.AUX_WIDTH))
    auxs[:, rec.RING_0 : rec.RING_IDX] = np.tile(ws[:, rec.MOTOR], (1, rec.RING_LEN))
    for i, (w, aux) in enumerate(zip(ws, auxs)):
        write_aux_params(aux, configs[i if len(configs) > 1 else 0], dt)
        for col, column in (values or {}).items():
            aux[col] = column[i]
        attitude_from_euler(w, aux)
        start_sensors(w, aux, first + i, dt)
    return auxs


GUST_PARAMS = ("SIM_GUST_SPD", "SIM_GUST_DIR", "SIM_GUST_T")
"""Setting any of these starts a gust (the environment's ENV_GUST_T back to 0)."""


def _gust(config: Config) -> tuple[float, ...]:
    return tuple(config.get_param(name) for name in GUST_PARAMS)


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
        self.config_changes = 0  # set_config calls so far: one number to watch for any change
        # The auxiliary records (record.AUX), only if some vehicle needs one.
        self.aux = (aux_records(self.ws, self.configs, self.dt) if needs_aux(self.ws)
                    else np.zeros((n, 0)))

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

    def nav_state(self, i: int = 0) -> np.ndarray:
        """The twelve states as vehicle i's autopilot knows them: the filter's estimate of now when
        the vehicle flies on one (SIM_SENSORS 1, SIM_EST_TRUTH 0), else the true state (a view)."""
        if self.flies_on_estimate(i):
            return self.aux[i, rec.EO_X : rec.EO_X + 12]
        return self.ws[i, rec.STATE]

    def flies_on_estimate(self, i: int = 0) -> bool:
        """Whether vehicle i flies on the filter's estimate (SIM_SENSORS 1, SIM_EST_TRUTH 0)."""
        w = self.ws[i]
        return bool(w[rec.K_SENSORS] and not w[rec.K_EST_TRUTH] and self.aux.shape[1])

    def on_estimate(self) -> np.ndarray:
        """Which vehicles fly on the filter's estimate (SIM_SENSORS 1, SIM_EST_TRUTH 0)."""
        if not self.aux.shape[1]:
            return np.zeros(len(self), dtype=bool)
        return (self.ws[:, rec.K_SENSORS] != 0.0) & (self.ws[:, rec.K_EST_TRUTH] == 0.0)

    def reported_ws(self) -> np.ndarray:
        """The rows as the autopilots report them (telemetry): those of vehicles flying on the
        filter's estimate with the twelve states replaced by it, in a copy; the rows themselves
        when no vehicle does."""
        if not self.aux.shape[1]:  # no vehicle runs the filter (on_estimate's first case), cheaply
            return self.ws
        on = self.on_estimate()
        if not on.any():
            return self.ws
        out = self.ws.copy()
        out[on, : 12] = self.aux[on, rec.EO_X : rec.EO_X + 12]
        return out

    def rotor_speeds(self, i: int = 0) -> np.ndarray:
        return self.ws[i, rec.W_1 : rec.W_1 + 4]

    # --- set-up ----------------------------------------------------------------------------
    def set_config(self, i: int, config: Config) -> None:
        """Replace vehicle i's parameters; they take effect at the next tick."""
        if config.plant.body and not self.configs[i].plant.body:
            attitude_from_euler(self.ws[i], self.aux[i])  # the Euler body left it behind
        gust = _gust(self.configs[i]) != _gust(config)
        switched_on = config.sensors.enabled and not self.configs[i].sensors.enabled
        write_params(self.ws[i], config, self.dt)
        write_aux_params(self.aux[i], config, self.dt)
        self.configs[i] = config
        self.config_changes += 1
        if self.aux.shape[1] == 0 and needs_aux(self.ws[i : i + 1]):
            # The first to need one: every vehicle gets one.
            self.aux = aux_records(self.ws, self.configs, self.dt)
        elif switched_on:
            start_sensors(self.ws[i], self.aux[i], i, self.dt)
        if gust and self.aux.shape[1]:
            self.aux[i, rec.ENV_GUST_T] = 0.0  # a gust set is a gust started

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
        write_aux_params(aux, self.configs[i], self.dt)
        attitude_from_euler(w, aux)
        start_sensors(w, aux, i, self.dt)
        w[rec.MEMORY] = 0.0
        w[rec.OUTER_MEMORY] = 0.0
        w[rec.AIR] = 0.0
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

    def fail_motor(self, i: int, motor: int, kind: int) -> None:
        """Vehicle i's motor (0..3) healthy, off or stuck at its present speed (record.MOTOR_*), as
        the actuator stage reads it from the auxiliary record (given to every vehicle if none had
        one); until the next reset."""
        if kind not in (rec.MOTOR_OK, rec.MOTOR_OFF, rec.MOTOR_STUCK) or not 0 <= motor < 4:
            raise ValueError(f"motor {motor}: no failure kind {kind}")
        if self.aux.shape[1] == 0:
            self.aux = aux_records(self.ws, self.configs, self.dt)
        self.aux[i, rec.MF_1 + motor] = kind
        self.aux[i, rec.MF_STUCK_1 + motor] = self.ws[i, rec.MOT_W + motor]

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
