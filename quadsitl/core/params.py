"""Plant, controller and setpoint parameters: frozen dataclasses with units, ranges and MAVLink names.

Every tunable value is declared once, here, as a dataclass field whose metadata carries its MAVLink
parameter name, unit, valid range and description. The parameter protocol, the TOML loader and the
docs all read this one declaration, so a name, unit or limit cannot drift between them.

Defaults are the paper's: Table 2 (plant) and Table 3 (gains). Values the paper does not give
(rotor coefficients, rotor-speed limit, motor lag) are ours and documented in docs/conventions.md.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator


class ConfigError(ValueError):
    """A configuration value is unknown, of the wrong type, or impossible. The message names the key."""


def _p(
    name: str,
    default: float,
    unit: str,
    doc: str,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    lo_open: bool = False,
    kind: type = float,
    uncertainty: tuple[str, float] | None = None,
    state: str | None = None,
    to_state: str = "",
) -> Any:
    """Declare one parameter: MAVLink name, default, unit, doc and the closed/open valid range.

    state: the record column (quadsitl.core.record) the physics reads it from, if it does;
    to_state: how the value is converted on the way there ("" as it is, "rad" from degrees,
    "steps" from seconds to whole ticks)."""
    return field(
        default=default,
        metadata={
            "param": name,
            "unit": unit,
            "doc": doc,
            "lo": lo,
            "hi": hi,
            "lo_open": lo_open,
            "kind": kind,
            "uncertainty": uncertainty,
            "state": state,
            "to_state": to_state,
        },
    )


@dataclass(frozen=True)
class Plant:
    """Rigid body and actuators (paper Table 2 and section 2.3). SI units."""

    mass_kg: float = _p("SIM_MASS", 1.25, "kg", "vehicle mass m", 0.0, lo_open=True,
                        uncertainty=("relative", 0.10), state="K_MASS")
    arm_length_m: float = _p("SIM_ARM_L", 0.265, "m", "arm length l, centre to rotor", 0.0,
                             lo_open=True, uncertainty=("absolute", 0.01), state="K_ARM")
    ixx_kgm2: float = _p("SIM_IXX", 0.0232, "kg·m²", "moment of inertia about body x", 0.0,
                         lo_open=True, uncertainty=("absolute", 0.01), state="K_IXX")
    iyy_kgm2: float = _p("SIM_IYY", 0.0232, "kg·m²", "moment of inertia about body y", 0.0,
                         lo_open=True, uncertainty=("absolute", 0.01), state="K_IYY")
    izz_kgm2: float = _p("SIM_IZZ", 0.0468, "kg·m²", "moment of inertia about body z", 0.0,
                         lo_open=True, uncertainty=("absolute", 0.01), state="K_IZZ")
    kt: float = _p("SIM_KT", 6.0e-6, "N/(rad/s)²", "rotor thrust coefficient kT (T_i = kT·Ω_i²)",
                   0.0, lo_open=True, state="K_KT")
    kq: float = _p("SIM_KQ", 1.0e-7, "N·m/(rad/s)²", "rotor reaction-torque coefficient kQ", 0.0,
                   lo_open=True, state="K_KQ")
    omega_max_rad_s: float = _p("SIM_OMEGA_MAX", 1000.0, "rad/s",
                                "maximum rotor speed Ω_max; T_max = 4·kT·Ω_max²", 0.0, lo_open=True,
                                state="K_OMEGA_MAX")
    omega_limit: int = _p("SIM_OMEGA_LIM", 0, "bool",
                          "1: clamp rotor speeds to [0, Ω_max]; 0: ideal (the paper)", 0, 1, kind=int,
                          state="K_OMEGA_LIM")
    motor_tau_s: float = _p("SIM_MOT_TAU", 0.0, "s", "motor first-order lag time constant (0: none)",
                            0.0, 1.0, state="K_MOT_TAU")
    motor_delay_s: float = _p("SIM_MOT_DELAY", 0.0, "s",
                              "motor transport delay, rounded to whole steps (0: none)", 0.0, 0.05,
                              state="K_DELAY_STEPS", to_state="steps")
    gravity_m_s2: float = _p("SIM_GRAVITY", 9.81, "m/s²", "gravitational acceleration g", 0.0,
                             lo_open=True, state="K_G")
    tilt_guard_deg: float = _p("SIM_TILT_GUARD", 89.0, "deg",
                               "|pitch| at which the Euler-angle model stops (singularity at 90°)",
                               1.0, 89.9, state="K_TILT_GUARD", to_state="rad")

    @property
    def thrust_max_n(self) -> float:
        """Collective thrust at Ω_max on all four rotors: the scale of normalised thrust."""
        return 4.0 * self.kt * self.omega_max_rad_s**2

    @property
    def ideal_actuators(self) -> bool:
        return self.motor_tau_s == 0.0 and self.motor_delay_s == 0.0 and not self.omega_limit


@dataclass(frozen=True)
class Gains:
    """The four PID laws of paper section 3 (Table 3), and optional output limits / anti-windup."""

    roll_p: float = _p("ATT_ROLL_P", 0.20, "N·m/rad", "roll proportional gain", 0.0, 100.0,
                       state="G_ROLL_P")
    roll_i: float = _p("ATT_ROLL_I", 0.0, "N·m/(rad·s)", "roll integral gain", 0.0, 100.0,
                       state="G_ROLL_I")
    roll_d: float = _p("ATT_ROLL_D", 0.15, "N·m·s/rad", "roll derivative gain (on −p)", 0.0, 100.0,
                       state="G_ROLL_D")
    pitch_p: float = _p("ATT_PITCH_P", 0.20, "N·m/rad", "pitch proportional gain", 0.0, 100.0,
                        state="G_PITCH_P")
    pitch_i: float = _p("ATT_PITCH_I", 0.0, "N·m/(rad·s)", "pitch integral gain", 0.0, 100.0,
                        state="G_PITCH_I")
    pitch_d: float = _p("ATT_PITCH_D", 0.15, "N·m·s/rad", "pitch derivative gain (on Δe/dt)", 0.0,
                        100.0, state="G_PITCH_D")
    yaw_p: float = _p("ATT_YAW_P", 0.80, "N·m/rad", "yaw proportional gain", 0.0, 100.0,
                      state="G_YAW_P")
    yaw_i: float = _p("ATT_YAW_I", 0.0, "N·m/(rad·s)", "yaw integral gain", 0.0, 100.0,
                      state="G_YAW_I")
    yaw_d: float = _p("ATT_YAW_D", 0.30, "N·m·s/rad", "yaw derivative gain (on Δe/dt)", 0.0, 100.0,
                      state="G_YAW_D")
    zvel_p: float = _p("ZVEL_P", 10.0, "N·s/m", "vertical-velocity proportional gain", 0.0, 1000.0,
                       state="G_ZVEL_P")
    zvel_i: float = _p("ZVEL_I", 0.2, "N/m", "vertical-velocity integral gain", 0.0, 1000.0,
                       state="G_ZVEL_I")
    zvel_d: float = _p("ZVEL_D", 0.0, "N·s²/m", "vertical-velocity derivative gain", 0.0, 1000.0,
                       state="G_ZVEL_D")
    moment_max_nm: float = _p("ATT_M_MAX", math.inf, "N·m",
                              "limit on |M1|, |M2| (inf: none, the paper)", 0.0, lo_open=True,
                              state="G_M_MAX")
    yaw_moment_max_nm: float = _p("ATT_MZ_MAX", math.inf, "N·m", "limit on |M3| (inf: none)", 0.0,
                                  lo_open=True, state="G_MZ_MAX")
    anti_windup: int = _p("ATT_AWU", 0, "bool",
                          "1: clamp each integral term to its output limit", 0, 1, kind=int,
                          state="G_AWU")


@dataclass(frozen=True)
class OuterLoop:
    """Position/velocity loop onto the attitude controller (Hold, takeoff, land, position targets).

    The paper leaves it to 'a complete flight-control system'; these are ours, sized so the loop is
    several times slower than the paper's sluggish attitude loop.
    """

    xy_p: float = _p("MPC_XY_P", 0.5, "1/s", "horizontal position error → velocity", 0.0, 10.0,
                     state="O_XY_P")
    xy_vel_p: float = _p("MPC_XY_VEL_P", 0.8, "1/s", "horizontal velocity error → acceleration",
                         0.0, 10.0, state="O_XY_VEL_P")
    xy_vel_max: float = _p("MPC_XY_VEL_MAX", 5.0, "m/s", "horizontal speed limit", 0.0, 50.0,
                           lo_open=True, state="O_XY_VEL_MAX")
    z_p: float = _p("MPC_Z_P", 1.0, "1/s", "vertical position error → climb rate", 0.0, 10.0,
                    state="O_Z_P")
    tilt_max_deg: float = _p("MPC_TILTMAX_AIR", 20.0, "deg", "tilt limit of the outer loop", 1.0,
                             60.0, state="O_TILT_MAX", to_state="rad")
    land_speed: float = _p("MPC_LAND_SPEED", 0.7, "m/s", "descent rate when landing", 0.05, 5.0)
    takeoff_speed: float = _p("MPC_TKO_SPEED", 1.5, "m/s", "climb rate during takeoff", 0.05, 5.0)


@dataclass(frozen=True)
class Setpoints:
    """How MAVLink setpoints map onto the controller (CONVENTIONS.md, Setpoints)."""

    thrust_mode: int = _p("ATT_THR_MODE", 0, "enum",
                          "SET_ATTITUDE_TARGET thrust: 0 collective (·T_max), 1 climb rate", 0, 1,
                          kind=int)
    zvel_max_dn: float = _p("ZVEL_MAX_DN", 2.0, "m/s", "descent rate at thrust 0 (climb-rate mode)",
                            0.0, 20.0, lo_open=True, state="O_ZVEL_DN")
    zvel_max_up: float = _p("ZVEL_MAX_UP", 2.0, "m/s", "climb rate at thrust 1 (climb-rate mode)",
                            0.0, 20.0, lo_open=True, state="O_ZVEL_UP")
    offboard_loss_s: float = _p("COM_OF_LOSS_T", 1.0, "s",
                                "PX4 OFFBOARD: setpoint silence after which the vehicle falls back to Hold",
                                0.0, 60.0, lo_open=True)
    guided_timeout_s: float = _p("GUID_TIMEOUT", 3.0, "s",
                                 "ArduCopter GUIDED: a velocity or attitude target older than this stops "
                                 "the vehicle (position targets are held until replaced)", 0.1, 5.0)


@dataclass(frozen=True)
class Landing:
    """Land detection, automatic disarming and the touchdown report (docs/sitl.md, "Landing").

    PX4 names and defaults (v1.15) for PX4's quantities; ArduCopter's land detector has fixed
    thresholds in its code, and its DISARM_DELAY is declared beside them. SIM_HARD_LAND is the
    simulator's own: neither autopilot has an impact detector.
    """

    disarm_land_s: float = _p("COM_DISARM_LAND", 2.0, "s",
                              "px4: disarm this long after landing is detected (<= 0: never)",
                              -1.0, 20.0)
    disarm_preflight_s: float = _p("COM_DISARM_PRFLT", 10.0, "s",
                                   "px4: disarm if armed this long without taking off (<= 0: never)",
                                   -1.0, 60.0)
    disarm_delay_s: float = _p("DISARM_DELAY", 10.0, "s",
                               "ardupilot: disarm this long after landed with low throttle (0: never); "
                               "LAND mode disarms at touchdown", 0.0, 127.0)
    z_vel_max: float = _p("LNDMC_Z_VEL_MAX", 0.25, "m/s",
                          "px4 land detector: |vertical speed| below this counts as not moving", 0.0,
                          10.0, lo_open=True)
    trigger_s: float = _p("LNDMC_TRIG_TIME", 1.0, "s",
                          "px4 land detector: how long the landed conditions must hold", 0.1, 10.0)
    hard_landing_m_s: float = _p("SIM_HARD_LAND", 1.5, "m/s",
                                 "touchdown speed above which a hard landing is reported", 0.0,
                                 50.0, lo_open=True)


@dataclass(frozen=True)
class Navigation:
    """Mission flight (docs/sitl.md, "Missions"): each personality reads its own autopilot's names,
    with that autopilot's units and defaults (PX4 v1.15, ArduCopter 4.5)."""

    xy_cruise: float = _p("MPC_XY_CRUISE", 5.0, "m/s", "px4: horizontal speed between mission waypoints",
                          0.0, 20.0, lo_open=True)
    acc_rad: float = _p("NAV_ACC_RAD", 10.0, "m", "px4: horizontal acceptance radius of a waypoint",
                        0.05, 200.0)
    alt_rad: float = _p("NAV_MC_ALT_RAD", 0.8, "m", "px4: vertical acceptance radius of a waypoint",
                        0.05, 10.0)
    z_auto_up: float = _p("MPC_Z_V_AUTO_UP", 3.0, "m/s", "px4: climb speed in missions", 0.5, 8.0)
    z_auto_dn: float = _p("MPC_Z_V_AUTO_DN", 1.5, "m/s", "px4: descent speed in missions", 0.5, 4.0)
    wp_speed: float = _p("WPNAV_SPEED", 1000.0, "cm/s", "ardupilot: horizontal speed in AUTO", 20.0,
                         2000.0)
    wp_radius: float = _p("WPNAV_RADIUS", 200.0, "cm", "ardupilot: a waypoint is reached within this",
                          5.0, 1000.0)
    wp_speed_up: float = _p("WPNAV_SPEED_UP", 250.0, "cm/s", "ardupilot: climb speed in AUTO", 10.0,
                            1000.0)
    wp_speed_dn: float = _p("WPNAV_SPEED_DN", 150.0, "cm/s", "ardupilot: descent speed in AUTO", 10.0,
                            500.0)
    mis_restart: int = _p("MIS_RESTART", 0, "enum",
                          "ardupilot: re-entering AUTO 0 resumes the mission, 1 restarts it", 0, 1,
                          kind=int)


@dataclass(frozen=True)
class Config:
    """Everything that defines one vehicle's physics and control."""

    plant: Plant = field(default_factory=Plant)
    gains: Gains = field(default_factory=Gains)
    outer: OuterLoop = field(default_factory=OuterLoop)
    setpoints: Setpoints = field(default_factory=Setpoints)
    landing: Landing = field(default_factory=Landing)
    navigation: Navigation = field(default_factory=Navigation)

    def replace_param(self, name: str, value: float) -> Config:
        """A copy with one MAVLink-named parameter changed; raises ConfigError if invalid."""
        spec = PARAMS[name.upper()] if name.upper() in PARAMS else None
        if spec is None:
            raise ConfigError(f"unknown parameter {name!r}")
        value = spec.check(value, key=name)
        group = getattr(self, spec.group)
        return dataclasses.replace(self, **{spec.group: dataclasses.replace(group, **{spec.field: value})})

    def get_param(self, name: str) -> float:
        spec = PARAMS[name.upper()]
        return getattr(getattr(self, spec.group), spec.field)


# ---------------------------------------------------------------------------------------------
# The registry of parameters, derived from the dataclass declarations above.


@dataclass(frozen=True)
class ParamSpec:
    name: str
    group: str
    field: str
    unit: str
    doc: str
    lo: float
    hi: float
    lo_open: bool
    kind: type
    default: float
    uncertainty: tuple[str, float] | None
    state: str | None  # the record column the physics reads it from
    to_state: str  # "", "rad" or "steps": the conversion on the way there

    def state_value(self, value: float, dt: float) -> float:
        """The value as the physics reads it (SI, radians, whole ticks)."""
        if self.to_state == "rad":
            return math.radians(value)
        if self.to_state == "steps":
            return round(value / dt)
        return value

    def check(self, value: Any, key: str | None = None) -> float:
        """Return the value as the right type, or raise ConfigError naming the key and the reason."""
        key = key or self.name
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {type(value).__name__} {value!r}")
        if math.isnan(value):
            raise ConfigError(f"{key}: NaN is not a valid value")
        if self.kind is int:
            if math.isinf(value) or value != int(value):
                raise ConfigError(f"{key}: expected a whole number, got {value!r}")
            value = int(value)
        else:
            value = float(value)
        too_low = value <= self.lo if self.lo_open else value < self.lo
        if too_low or value > self.hi:
            lo_txt = f"{'>' if self.lo_open else '≥'} {self.lo:g}"
            raise ConfigError(
                f"{key}: {value!r} is out of range (must be {lo_txt} and ≤ {self.hi:g} {self.unit})"
            )
        if self.kind is float and math.isinf(value) and not math.isinf(self.default):
            raise ConfigError(f"{key}: must be finite")
        return value


_GROUPS = {"plant": Plant, "gains": Gains, "outer": OuterLoop, "setpoints": Setpoints,
           "landing": Landing, "navigation": Navigation}


def _build_registry() -> dict[str, ParamSpec]:
    specs: dict[str, ParamSpec] = {}
    for group, cls in _GROUPS.items():
        for f in dataclasses.fields(cls):
            m = f.metadata
            specs[m["param"]] = ParamSpec(
                m["param"], group, f.name, m["unit"], m["doc"], m["lo"], m["hi"], m["lo_open"],
                m["kind"], f.default, m["uncertainty"], m["state"], m["to_state"],
            )
    return specs


PARAMS: dict[str, ParamSpec] = _build_registry()
"""Every parameter, by MAVLink name, in declaration order (that order is the PARAM index)."""

STATE_PARAMS: tuple[ParamSpec, ...] = tuple(s for s in PARAMS.values() if s.state is not None)
"""The parameters the physics reads, in declaration order: the record's PARAMS section."""


def iter_params(config: Config) -> Iterator[tuple[ParamSpec, float]]:
    for spec in PARAMS.values():
        yield spec, getattr(getattr(config, spec.group), spec.field)


# ---------------------------------------------------------------------------------------------
# Presets and TOML


def paper() -> Config:
    """The paper's vehicle: Table 2 plant, Table 3 gains, ideal actuators, no limits."""
    return Config()


def realistic() -> Config:
    """The paper's vehicle with real actuators: rotor-speed limits, 30 ms lag, 10 ms delay,
    moment limits with anti-windup."""
    return Config(
        plant=Plant(omega_limit=1, motor_tau_s=0.03, motor_delay_s=0.01),
        gains=Gains(moment_max_nm=1.5, yaw_moment_max_nm=0.3, anti_windup=1),
    )


AIRFRAMES = {"paper": paper, "realistic": realistic}


def airframe(name: str) -> Config:
    """A built-in airframe by name, or a TOML file's path."""
    if name in AIRFRAMES:
        return AIRFRAMES[name]()
    path = Path(name)
    if path.suffix == ".toml" or path.exists():
        return load_config(path)
    raise ConfigError(f"airframe: unknown airframe {name!r} (built in: {', '.join(AIRFRAMES)}, or a .toml file)")


def apply_params(config: Config, table: dict[str, Any], where: str = "params") -> Config:
    """Apply a {PARAM_NAME: value} table (names case-insensitive) onto config."""
    for key, value in table.items():
        name = key.upper()
        if name not in PARAMS:
            raise ConfigError(f"{where}.{key}: unknown parameter{_suggest(name)}")
        config = config.replace_param(name, PARAMS[name].check(value, key=f"{where}.{key}"))
    return config


def config_from_table(doc: dict[str, Any], where: str = "") -> Config:
    """Build a Config from a parsed TOML table: `airframe = "paper"` (base) and `[params]`."""
    known = {"airframe", "params"}
    for key in doc:
        if key not in known:
            raise ConfigError(f"{where}{key}: unknown key (expected one of: {', '.join(sorted(known))})")
    base = doc.get("airframe", "paper")
    if not isinstance(base, str) or base not in AIRFRAMES:
        raise ConfigError(f"{where}airframe: expected one of {', '.join(AIRFRAMES)}, got {base!r}")
    params = doc.get("params", {})
    if not isinstance(params, dict):
        raise ConfigError(f"{where}params: expected a table")
    return apply_params(AIRFRAMES[base](), params, where=f"{where}params")


def read_toml(path: str | Path) -> tuple[dict[str, Any], str]:
    """Parse a TOML file → (table, text); a missing or malformed file is a ConfigError naming it."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


def load_config(path: str | Path) -> Config:
    """Load an airframe/controller TOML file (see presets/example.toml)."""
    doc, _ = read_toml(path)
    return config_from_table(doc, where=f"{path}: ")


def _suggest(name: str) -> str:
    import difflib

    close = difflib.get_close_matches(name, PARAMS, n=1)
    return f" (did you mean {close[0]}?)" if close else ""
