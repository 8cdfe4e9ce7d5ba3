"""The vehicle record: one float64 row per vehicle holding everything one physics tick reads or writes.

A batch of N vehicles is one C-contiguous array of shape (N, WIDTH). Keeping state, controller memory,
commands, parameters and outputs in one row means the compiled kernel takes a single array argument
(cheap to call once per tick for one vehicle) and touches one contiguous stretch of memory per vehicle
(fast for 10⁶ vehicles). Python code reads and writes it through the named column ranges below, as
views, so there is no copying between the SITL layer and the physics.

Column names are module constants so the kernel compiles them in as literals.
"""

from __future__ import annotations

# --- state (paper section 2.2, CONVENTIONS order) -------------------------------------------
X, Y, Z, VX, VY, VZ, PHI, THETA, PSI, P, Q, R = range(12)
STATE = slice(0, 12)
STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r")

# --- controller memory: integrals Σe·dt and previous errors e_{k−1} -------------------------
I_ROLL, I_PITCH, I_YAW, I_ZVEL = range(12, 16)
E_ROLL, E_PITCH, E_YAW, E_ZVEL = range(16, 20)
MEMORY = slice(12, 20)

# --- commands -----------------------------------------------------------------------------
C_PHI, C_THETA, C_PSI = range(20, 23)  # attitude reference (rad)
C_P, C_Q, C_R = range(23, 26)  # body-rate reference (rad/s)
C_ZDOT = 26  # vertical-velocity reference (m/s, NED: + is down)
C_THRUST = 27  # collective thrust (N), used when MODE_COLLECTIVE
C_X, C_Y, C_Z = range(28, 31)  # position target (m, NED)
C_VX, C_VY, C_VZ = range(31, 34)  # velocity target / feed-forward (m/s, NED)
C_MODE = 34  # bit flags below
COMMANDS = slice(20, 35)

MODE_RATES = 1  # attitude reference is integrated from the body-rate reference
MODE_COLLECTIVE = 2  # thrust is C_THRUST instead of the vertical-velocity loop
MODE_POS_XY = 4  # outer loop: horizontal position target
MODE_VEL_XY = 8  # outer loop: horizontal velocity target (feed-forward with POS_XY)
MODE_POS_Z = 16  # outer loop: vertical position target → C_ZDOT
MODE_VEL_Z = 32  # vertical velocity feed-forward with POS_Z

# --- plant parameters (SI; angles in rad) -----------------------------------------------------
K_MASS, K_ARM, K_IXX, K_IYY, K_IZZ, K_KT, K_KQ = range(35, 42)
K_OMEGA_MAX, K_OMEGA_LIM, K_MOT_TAU, K_DELAY_STEPS, K_G, K_TILT_GUARD = range(42, 48)
# --- gains and limits ---------------------------------------------------------------------
G_ROLL_P, G_ROLL_I, G_ROLL_D = range(48, 51)
G_PITCH_P, G_PITCH_I, G_PITCH_D = range(51, 54)
G_YAW_P, G_YAW_I, G_YAW_D = range(54, 57)
G_ZVEL_P, G_ZVEL_I, G_ZVEL_D = range(57, 60)
G_M_MAX, G_MZ_MAX, G_AWU = range(60, 63)
# --- outer loop -----------------------------------------------------------------------------
O_XY_P, O_XY_VEL_P, O_XY_VEL_MAX, O_Z_P, O_TILT_MAX, O_ZVEL_UP, O_ZVEL_DN = range(63, 70)
PARAMS = slice(35, 70)

# --- status -----------------------------------------------------------------------------------
S_STATUS, S_LANDED, S_ARMED = range(70, 73)
STATUS_OK, STATUS_SINGULAR, STATUS_NONFINITE = 0, 1, 2
STATUS_TEXT = {
    STATUS_OK: "ok",
    STATUS_SINGULAR: "stopped: pitch reached the Euler-angle singularity guard",
    STATUS_NONFINITE: "stopped: the state became non-finite (NaN or inf)",
}

# --- outputs of the last tick ---------------------------------------------------------------
U_T, U_M1, U_M2, U_M3 = range(73, 77)  # thrust and moments applied to the rigid body
W_1, W_2, W_3, W_4 = range(77, 81)  # rotor speeds (rad/s) after the motor model
PID_ROLL, PID_PITCH, PID_YAW, PID_ZVEL = 81, 84, 87, 90  # each followed by its P, I, D terms
OUTPUTS = slice(73, 93)

# --- motor model memory ---------------------------------------------------------------------
RING_LEN = 6  # longest transport delay, in steps (keeps a vehicle under 1 KB)
MOT_W = 93  # 4 rotor speeds (lag state)
RING = 97  # RING_LEN × 4 commanded rotor speeds
RING_IDX = RING + 4 * RING_LEN
MOTOR = slice(MOT_W, RING_IDX + 1)

WIDTH = RING_IDX + 1
"""Columns per vehicle: WIDTH × 8 bytes of memory per vehicle."""
