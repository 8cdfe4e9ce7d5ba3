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

from quadsitl.core.params import STATE_PARAMS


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
))

# The motors' transport delay: a ring of the last RING_LEN commanded rotor speeds (4 each, slot
# 4·k + rotor), then the ring's next index.
RING_LEN = 6  # longest transport delay, in steps

AUX = Layout((
    ("RING", (*(f"RING_{k}" for k in range(4 * RING_LEN)), "RING_IDX")),
    # The quaternion body's attitude, [w, x, y, z] rotating body vectors into NED: what it
    # integrates (PHI, THETA, PSI are derived from it after every step). Set from the Euler angles
    # whenever Python writes the attitude (Fleet.reset, a switch to SIM_BODY 1); the Euler body
    # neither reads nor updates it.
    ("ATTITUDE_Q", ("Q_W", "Q_X", "Q_Y", "Q_Z")),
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


AUX_USERS = (K_DELAY_STEPS, K_BODY)  # noqa: F821 (made from LAYOUT above)
"""The parameter columns that put a vehicle on the auxiliary record: any non-zero means it needs
one (a motor delay uses RING, the quaternion body ATTITUDE_Q)."""
STATE_NAMES = tuple(n.lower() for n in LAYOUT.names("STATE"))  # the CSV header: x, y, …, r

# C_MODE flags.
MODE_RATES = 1  # attitude reference is integrated from the body-rate reference
MODE_COLLECTIVE = 2  # thrust is C_THRUST instead of the vertical-velocity loop
MODE_POS_XY = 4  # outer loop: horizontal position target
MODE_VEL_XY = 8  # outer loop: horizontal velocity target (feed-forward with POS_XY)
MODE_POS_Z = 16  # outer loop: vertical position target → C_ZDOT
MODE_VEL_Z = 32  # vertical velocity feed-forward with POS_Z

# S_STATUS values.
STATUS_OK, STATUS_SINGULAR, STATUS_NONFINITE = 0, 1, 2
STATUS_TEXT = {
    STATUS_OK: "ok",
    STATUS_SINGULAR: "stopped: pitch reached the Euler-angle singularity guard",
    STATUS_NONFINITE: "stopped: the state became non-finite (NaN or inf)",
}
