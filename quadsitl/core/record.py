"""The vehicle record: one float64 row per vehicle holding what one physics tick reads or writes,
declared once below as named sections of named columns.

Every column index, section slice and column list in the package is derived from LAYOUT: a module
constant per column (`record.PHI`, `record.C_ZDOT`, …, made from the declaration, so the kernel
compiles them in as literals), a slice per section (`record.STATE`, …), and `LAYOUT.cols(...)` for
lists by name. The parameter section is not written here at all: it is the parameters of
quadsitl.core.params that declare a `state` column, in their declaration order, and
`params.write_state` fills it from a Config.

A batch of N vehicles is one C-contiguous array of shape (N, WIDTH): one contiguous stretch of memory
per vehicle, and a single array argument for the compiled tick (cheap to call once per tick for one
vehicle, fast for 10⁶). State that only some airframes need lives outside the row, in the auxiliary
record `AUX` (the motors' transport-delay buffer, the quaternion body's attitude), an array a Fleet
allocates only when a vehicle needs it.
"""

from __future__ import annotations

from quadsitl.core.params import AUX_PARAMS, STATE_PARAMS


class Layout:
    """Named sections of named columns, laid end to end."""

    def __init__(self, sections: tuple[tuple[str, tuple[str, ...]], ...]) -> None:
        self.index: dict[str, int] = {}
        self.sections: dict[str, slice] = {}
        for section, names in sections:
            start = len(self.index)
            for name in names:
                if name in self.index:
                    raise ValueError(f"column {name} declared twice")
                self.index[name] = len(self.index)
            self.sections[section] = slice(start, len(self.index))
        self.width = len(self.index)

    def cols(self, *names: str) -> list[int]:
        """The columns of these names, in the order given."""
        return [self.index[n] for n in names]

    def names(self, section: str) -> tuple[str, ...]:
        s = self.sections[section]
        return tuple(n for n, i in self.index.items() if s.start <= i < s.stop)


def _numbered(prefix: str, n: int) -> tuple[str, ...]:
    return tuple(f"{prefix}{k}" for k in range(1, n + 1))


LAYOUT = Layout((
    # Paper section 2.2, in its order.
    ("STATE", ("X", "Y", "Z", "VX", "VY", "VZ", "PHI", "THETA", "PSI", "P", "Q", "R")),
    # The PID laws' memory: integrals Σe·dt, then previous errors e_{k−1}.
    ("MEMORY", ("I_ROLL", "I_PITCH", "I_YAW", "I_ZVEL", "E_ROLL", "E_PITCH", "E_YAW", "E_ZVEL")),
    # What the vehicle is told to do (SI, NED, rad): attitude, body rates, ż, collective thrust (N),
    # position and velocity targets of the outer loop, and the MODE_* flags below.
    ("COMMANDS", ("C_PHI", "C_THETA", "C_PSI", "C_P", "C_Q", "C_R", "C_ZDOT", "C_THRUST",
                  "C_X", "C_Y", "C_Z", "C_VX", "C_VY", "C_VZ", "C_MODE")),
    ("PARAMS", tuple(spec.state for spec in STATE_PARAMS)),
    ("STATUS", ("S_STATUS", "S_LANDED", "S_ARMED")),
    # Outputs of the last tick: thrust and moments applied to the body, rotor speeds (rad/s) after
    # the motor model, and the P, I, D terms of roll, pitch, yaw and ż.
    ("OUTPUTS", ("U_T", "U_M1", "U_M2", "U_M3", *_numbered("W_", 4),
                 *(f"PID_{axis}{term}" for axis in ("ROLL", "PITCH", "YAW", "ZVEL")
                   for term in ("", "_I", "_D")))),
    # The motor model's lag state: the four rotor speeds.
    ("MOTOR", ("MOT_W", "MOT_W_2", "MOT_W_3", "MOT_W_4")),
    # The outer loop's memory: the horizontal velocity errors' integrals (m), NED.
    ("OUTER_MEMORY", ("I_VX", "I_VY")),
    # The air at the last tick (model/environment.py): the true wind (NED, m/s; the velocity of the
    # air) and the airspeed, the air-relative speed (zero wind without an auxiliary record).
    ("AIR", ("WIND_N", "WIND_E", "WIND_D", "AIRSPEED")),
))

# The motors' transport delay: a ring of the last RING_LEN commanded rotor speeds (4 each, slot
# 4·k + rotor), then the ring's next index.
RING_LEN = 6  # longest transport delay, in steps
GPS_SLOTS = 8  # GNSS fixes in flight at once, at most (SIM_GPS_DELAY × SIM_GPS_RATE < this)
EKF_RING = 64  # the longest delayed horizon, in ticks (EKF2_GPS_DELAY / dt ≤ EKF_RING − 1)
EKF_SLOT = 12  # per tick: delta angle, delta velocity, baro, its flag, magnetometer, its flag
EKF_N = 15  # error states: attitude, velocity, position, gyro bias, accelerometer bias
IMU_DELAY = 20  # a delayed sensor's samples arrive this many ticks late (0.2 s at 100 Hz)

AUX = Layout((
    # The parameters only vehicles with an auxiliary record read (the sensors', the filter's):
    # core/params.py's declarations with aux=True, in their order, as PARAMS in the row.
    ("PARAMS_AUX", tuple(spec.state for spec in AUX_PARAMS)),
    # The vehicle's number in its batch (row k of Fleet(first=…) is first + k): the key of its
    # environment's and sensors' random streams (core/streams.py), so its noise depends on nothing else.
    ("IDENTITY", ("VEHICLE",)),
    ("RING", (*(f"RING_{k}" for k in range(4 * RING_LEN)), "RING_IDX")),
    # The quaternion body's attitude, [w, x, y, z] rotating body vectors into NED: what it
    # integrates (PHI, THETA, PSI are derived from it after every step). Set from the Euler angles
    # whenever Python writes the attitude (Fleet.reset, a switch to SIM_BODY 1); the Euler body
    # neither reads nor updates it.
    ("ATTITUDE_Q", ("Q_W", "Q_X", "Q_Y", "Q_Z")),
    # The environment stage's memory (model/environment.py): the steady wind as filtered by
    # SIM_WIND_TC (NED), ArduPilot's turbulence (horizontal, vertical speed), the Dryden states
    # (along the mean wind in m/s; across it and down, each the two normalised states of the
    # second-order shaping), the time since the gust started, and the tick count the random draws
    # are numbered by.
    ("ENV", ("ENV_SN", "ENV_SE", "ENV_SD", "ENV_TH", "ENV_TV", "ENV_DU", "ENV_DV", "ENV_DV2", "ENV_DW", "ENV_DW2",
             "ENV_GUST_T", "ENV_TICK")),
    # The battery (model/battery.py): charge used (A·s), terminal voltage (V), current (A).
    ("BATTERY", ("BAT_USED", "BAT_V", "BAT_I")),
    # Motor failures injected (autopilot/motor_failures.py), per motor: 0 healthy, 1 off, 2 stuck (MOTOR_*
    # below), and the speed a stuck motor keeps (rad/s).
    ("MOTOR_FAIL", ("MF_1", "MF_2", "MF_3", "MF_4", "MF_STUCK_1", "MF_STUCK_2", "MF_STUCK_3",
                    "MF_STUCK_4")),
    # The simulated sensors (model/sensors.py): the tick count (the draw counter of the random
    # streams, and the clock of the sample rates), the true specific force of the last step (body frame, what SIM_STATE reports), the
    # biases and drift of now, the last readings (IMU of the last step, baro and magnetometer with
    # a flag set on the tick they arrive), the GNSS fixes in flight (a queue of GPS_SLOTS fixes:
    # the tick each arrives, position, velocity) and the one that arrived last, and a ring of the
    # last IMU_DELAY IMU readings (gyro, accelerometer: 6 per tick), which a delayed IMU reads
    # from; the barometer's and the magnetometer's latest undelayed samples and, per tick, a ring of
    # the last IMU_DELAY of them, which a delayed baro or magnetometer reads from. (The injected
    # failures are parameters, SIM_FAIL_*, in PARAMS_AUX.)
    ("SENSORS", ("SN_TICK", "SN_F_X", "SN_F_Y", "SN_F_Z", "SN_BG_X", "SN_BG_Y", "SN_BG_Z", "SN_BA_X", "SN_BA_Y",
                 "SN_BA_Z", "SN_BARO_DRIFT", "SN_GYR_X", "SN_GYR_Y", "SN_GYR_Z", "SN_ACC_X",
                 "SN_ACC_Y", "SN_ACC_Z", "SN_BARO", "SN_BARO_NEW", "SN_MAG_X", "SN_MAG_Y", "SN_MAG_Z",
                 "SN_MAG_NEW", "SN_GPS_SENT", "SN_GPS_GOT",
                 *(f"SN_GQ_{k}_{c}" for k in range(GPS_SLOTS) for c in ("DUE", "X", "Y", "Z", "VX", "VY", "VZ")),
                 "SN_GPS_X", "SN_GPS_Y", "SN_GPS_Z", "SN_GPS_VX", "SN_GPS_VY", "SN_GPS_VZ",
                 "SN_GPS_NEW", "SN_GPS_FIX", "SN_GPS_SATS",
                 *(f"SN_ID_{k}" for k in range(6 * IMU_DELAY)),
                 "SN_BD_LAST", *(f"SN_BD_{k}" for k in range(IMU_DELAY)),
                 "SN_MD_LAST_X", "SN_MD_LAST_Y", "SN_MD_LAST_Z", *(f"SN_MD_{k}" for k in range(3 * IMU_DELAY)))),
    # The extended Kalman filter (estimation/ekf.py) on its delayed horizon: the nominal state
    # (attitude quaternion, velocity, position, gyro and accelerometer biases), the error-state
    # covariance P (15 × 15, row-major) and scratch of the same size, the ring of the last EKF_RING
    # IMU, barometer and magnetometer samples it has yet to reach (EKF_SLOT floats each), the
    # ring's next slot and fill, the estimate of now (the twelve states and the quaternion), the
    # last innovation test ratios and the tick of the last GNSS fusion.
    ("EKF", ("EK_QW", "EK_QX", "EK_QY", "EK_QZ", "EK_VX", "EK_VY", "EK_VZ", "EK_X", "EK_Y", "EK_Z",
             "EK_BGX", "EK_BGY", "EK_BGZ", "EK_BAX", "EK_BAY", "EK_BAZ",
             *(f"EK_P{k}" for k in range(EKF_N * EKF_N)), *(f"EK_S{k}" for k in range(EKF_N * EKF_N)),
             *(f"EK_R{k}" for k in range(EKF_RING * EKF_SLOT)), "EK_RING_IDX", "EK_RING_N",
             "EO_X", "EO_Y", "EO_Z", "EO_VX", "EO_VY", "EO_VZ", "EO_PHI", "EO_THETA", "EO_PSI",
             "EO_P", "EO_Q", "EO_R", "EO_QW", "EO_QX", "EO_QY", "EO_QZ",
             "EK_TR_POS", "EK_TR_VEL", "EK_TR_HGT", "EK_TR_MAG", "EK_GPS_TICK")),
))
"""The auxiliary record: per-vehicle state that only some airframes use, in an array of its own
(N × AUX_WIDTH), allocated only when some vehicle needs it (else N × 0), so that the paper
setting's vehicles carry none of it. A stage that keeps such state adds a section here and the
parameter column that switches it on to AUX_USERS."""

for _layout in (LAYOUT, AUX):
    for _names in (_layout.index, _layout.sections):
        if set(_names) & set(globals()):
            raise ValueError(f"record names shadow module names: {sorted(set(_names) & set(globals()))}")
        globals().update(_names)
WIDTH = LAYOUT.width
"""Columns per vehicle: WIDTH × 8 bytes of memory per vehicle."""
AUX_WIDTH = AUX.width



def columns(*names: str) -> list[int]:
    """The columns of these names as the recorders number them (column)."""
    return [column(n) for n in names]


def column(name: str) -> int:
    """The column of this name as the recorders number them: a row's column, or WIDTH + c for
    column c of the auxiliary record."""
    return LAYOUT.index[name] if name in LAYOUT.index else WIDTH + AUX.index[name]


AUX_USERS = (K_DELAY_STEPS, K_BODY, K_WIND_SPD, K_WIND_TURB, K_GUST_SPD, K_BATT_CAP, K_SENSORS)  # noqa: F821
"""The parameter columns that put a vehicle on the auxiliary record: any non-zero means it needs
one (a motor delay uses RING, the quaternion body ATTITUDE_Q, the wind ENV, a battery BATTERY,
the sensors SENSORS and EKF)."""
STATE_NAMES = tuple(n.lower() for n in LAYOUT.names("STATE"))  # the CSV header: x, y, …, r

# The error-state covariance's diagonal (estimation/ekf.py's P, of the filter's delayed horizon).
EK_P_DIAG = tuple(EK_P0 + i * (EKF_N + 1) for i in range(EKF_N))  # noqa: F821

# C_MODE flags.
MODE_RATES = 1  # attitude reference is integrated from the body-rate reference
MODE_COLLECTIVE = 2  # thrust is C_THRUST instead of the vertical-velocity loop
MODE_POS_XY = 4  # outer loop: horizontal position target
MODE_VEL_XY = 8  # outer loop: horizontal velocity target (feed-forward with POS_XY)
MODE_POS_Z = 16  # outer loop: vertical position target → C_ZDOT
MODE_VEL_Z = 32  # vertical velocity feed-forward with POS_Z

# MF_* values.
MOTOR_OK, MOTOR_OFF, MOTOR_STUCK = 0, 1, 2

# S_STATUS values.
STATUS_OK, STATUS_SINGULAR, STATUS_NONFINITE = 0, 1, 2
STATUS_TEXT = {
    STATUS_OK: "ok",
    STATUS_SINGULAR: "stopped: pitch reached the Euler-angle singularity guard",
    STATUS_NONFINITE: "stopped: the state became non-finite (NaN or inf)",
}
