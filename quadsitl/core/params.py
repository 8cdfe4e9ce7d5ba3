"""Every parameter, declared once: frozen dataclasses whose fields carry unit, range, default, the
record column the physics reads, and the name (and unit) each autopilot personality gives it.

A field is one quantity in the simulator's units (SI; angles of limits in degrees). Its metadata
says what PX4 calls it (the simulator's own name for the quantity, its key in PARAMS) and what
ArduCopter calls it, with the scale between the units (WPNAV_SPEED cm/s = 100 × MPC_XY_CRUISE m/s),
and the default where the two autopilots differ (DISARM_DELAY 10 s, COM_DISARM_LAND 2 s). The
simulator's own quantities (SIM_*, ATT_*, ZVEL_*) have the same name in both. The parameter protocol,
the parameter files, the TOML loader and the record all read this one declaration, so a name, unit,
limit or conversion cannot drift between them (docs/architecture.md, "Parameters").

Defaults are the paper's where it gives them (Table 2 plant, Table 3 gains), the autopilots' for the
autopilots' quantities (PX4 v1.15, ArduCopter 4.5), ours otherwise (docs/conventions.md).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

PERSONALITIES = ("px4", "ardupilot")
SAME = "same"  # an autopilot name that is the simulator's own name, in the simulator's unit


_RAD_PER_DEG = math.pi / 180.0  # math.radians(x) is x · this, bit for bit


class ConfigError(ValueError):
    """A configuration value is unknown, of the wrong type, or impossible. The message names the key."""


@dataclass(frozen=True)
class Name:
    """One autopilot's name for a quantity: its value there is scale × the simulator's value (or
    encode(value) where the relation is not a scale), in `unit`, within [lo, hi] of that unit."""

    name: str
    scale: float = 1.0
    unit: str | None = None  # None: the quantity's unit
    lo: float | None = None  # None: the quantity's limit × scale
    hi: float | None = None
    kind: type | None = None  # None: the quantity's (int names travel as MAV_PARAM_TYPE_INT32)
    encode: Callable[[float], float] | None = None  # simulator value → this name's value
    decode: Callable[[float], float] | None = None  # and back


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
    aux: bool = False,
    px4: Name | str | None = SAME,
    ardupilot: Name | str | tuple[Name, ...] | None = None,
    defaults: dict[str, float] | None = None,
) -> Any:
    """Declare one quantity: the simulator's name (PX4's where PX4 has one), default, unit, doc and
    valid range (closed, or open at lo).

    state: the record column (quadsitl.core.record) the physics reads it from, if it does (aux: a
    column of the auxiliary record, for what only vehicles with one read: the sensors, the filter);
    to_state: how the value is converted on the way there ("" as it is, "rad" from degrees,
    "steps" from seconds to whole ticks, "ms_steps" from milliseconds, "period" from a rate in Hz to
    the whole ticks between samples, at least 1).
    px4, ardupilot: the personality's name(s) for it (SAME: `name`, in `unit`; None: not a parameter
    of that autopilot, the value stays at its default there); defaults: the default per personality
    where it is not `default`."""
    return field(
        default=default,
        metadata={
            "param": name, "unit": unit, "doc": doc, "lo": lo, "hi": hi, "lo_open": lo_open,
            "kind": kind, "uncertainty": uncertainty, "state": state, "to_state": to_state,
            "aux": aux, "names": {"px4": px4, "ardupilot": ardupilot}, "defaults": defaults or {},
        },
    )


def _sim(*args: Any, **kw: Any) -> Any:
    """A quantity of the simulator's own (SIM_*, ATT_*, ZVEL_*): the same name in both personalities."""
    return _p(*args, ardupilot=SAME, **kw)


def _guid_options_encode(thrust_mode: float) -> float:
    """ATT_THR_MODE → ArduCopter's GUID_OPTIONS: bit 3 (8) set means collective thrust (mode 0)."""
    return 8 if thrust_mode == 0 else 0


def _guid_options_decode(options: float) -> float:
    return 0 if int(options) & 8 else 1


@dataclass(frozen=True)
class Plant:
    """Rigid body and actuators (paper Table 2 and section 2.3). SI units."""

    mass_kg: float = _sim("SIM_MASS", 1.25, "kg", "vehicle mass m", 0.0, lo_open=True,
                          uncertainty=("relative", 0.10), state="K_MASS")
    arm_length_m: float = _sim("SIM_ARM_L", 0.265, "m", "arm length l, centre to rotor", 0.0,
                               lo_open=True, uncertainty=("absolute", 0.01), state="K_ARM")
    ixx_kgm2: float = _sim("SIM_IXX", 0.0232, "kg·m²", "moment of inertia about body x", 0.0,
                           lo_open=True, uncertainty=("absolute", 0.01), state="K_IXX")
    iyy_kgm2: float = _sim("SIM_IYY", 0.0232, "kg·m²", "moment of inertia about body y", 0.0,
                           lo_open=True, uncertainty=("absolute", 0.01), state="K_IYY")
    izz_kgm2: float = _sim("SIM_IZZ", 0.0468, "kg·m²", "moment of inertia about body z", 0.0,
                           lo_open=True, uncertainty=("absolute", 0.01), state="K_IZZ")
    kt: float = _sim("SIM_KT", 6.0e-6, "N/(rad/s)²", "rotor thrust coefficient kT (T_i = kT·Ω_i²)",
                     0.0, lo_open=True, state="K_KT")
    kq: float = _sim("SIM_KQ", 1.0e-7, "N·m/(rad/s)²", "rotor reaction-torque coefficient kQ", 0.0,
                     lo_open=True, state="K_KQ")
    omega_max_rad_s: float = _sim("SIM_OMEGA_MAX", 1000.0, "rad/s",
                                  "maximum rotor speed Ω_max; T_max = 4·kT·Ω_max²", 0.0, lo_open=True,
                                  state="K_OMEGA_MAX")
    omega_limit: int = _sim("SIM_OMEGA_LIM", 0, "bool",
                            "1: clamp rotor speeds to [0, Ω_max]; 0: ideal (the paper)", 0, 1, kind=int,
                            state="K_OMEGA_LIM")
    motor_tau_s: float = _sim("SIM_MOT_TAU", 0.0, "s", "motor first-order lag time constant (0: none)",
                              0.0, 1.0, state="K_MOT_TAU")
    motor_delay_s: float = _sim("SIM_MOT_DELAY", 0.0, "s",
                                "motor transport delay, rounded to whole steps (0: none)", 0.0, 0.05,
                                state="K_DELAY_STEPS", to_state="steps")
    gravity_m_s2: float = _sim("SIM_GRAVITY", 9.81, "m/s²", "gravitational acceleration g", 0.0,
                               lo_open=True, state="K_G")
    tilt_guard_deg: float = _sim("SIM_TILT_GUARD", 89.0, "deg",
                                 "|pitch| at which the Euler-angle body (SIM_BODY 0) stops "
                                 "(singularity at 90°)", 1.0, 89.9, state="K_TILT_GUARD",
                                 to_state="rad")
    body: int = _sim("SIM_BODY", 0, "enum",
                     "rigid-body attitude model: 0 Euler angles (the paper's, stops at SIM_TILT_GUARD), "
                     "1 quaternion (every attitude)", 0, 1, kind=int, state="K_BODY")

    @property
    def thrust_max_n(self) -> float:
        """Collective thrust at Ω_max on all four rotors: the scale of normalised thrust."""
        return 4.0 * self.kt * self.omega_max_rad_s**2

    @property
    def ideal_actuators(self) -> bool:
        return self.motor_tau_s == 0.0 and self.motor_delay_s == 0.0 and not self.omega_limit


@dataclass(frozen=True)
class Gains:
    """The four PID laws of paper section 3 (Table 3), optional output limits / anti-windup, and the
    choice of attitude controller with the geometric one's gains."""

    roll_p: float = _sim("ATT_ROLL_P", 0.20, "N·m/rad", "roll proportional gain", 0.0, 100.0,
                         state="G_ROLL_P")
    roll_i: float = _sim("ATT_ROLL_I", 0.0, "N·m/(rad·s)", "roll integral gain", 0.0, 100.0,
                         state="G_ROLL_I")
    roll_d: float = _sim("ATT_ROLL_D", 0.15, "N·m·s/rad", "roll derivative gain (on −p)", 0.0, 100.0,
                         state="G_ROLL_D")
    pitch_p: float = _sim("ATT_PITCH_P", 0.20, "N·m/rad", "pitch proportional gain", 0.0, 100.0,
                          state="G_PITCH_P")
    pitch_i: float = _sim("ATT_PITCH_I", 0.0, "N·m/(rad·s)", "pitch integral gain", 0.0, 100.0,
                          state="G_PITCH_I")
    pitch_d: float = _sim("ATT_PITCH_D", 0.15, "N·m·s/rad", "pitch derivative gain (on Δe/dt)", 0.0,
                          100.0, state="G_PITCH_D")
    yaw_p: float = _sim("ATT_YAW_P", 0.80, "N·m/rad", "yaw proportional gain", 0.0, 100.0,
                        state="G_YAW_P")
    yaw_i: float = _sim("ATT_YAW_I", 0.0, "N·m/(rad·s)", "yaw integral gain", 0.0, 100.0,
                        state="G_YAW_I")
    yaw_d: float = _sim("ATT_YAW_D", 0.30, "N·m·s/rad", "yaw derivative gain (on Δe/dt)", 0.0, 100.0,
                        state="G_YAW_D")
    zvel_p: float = _sim("ZVEL_P", 10.0, "N·s/m", "vertical-velocity proportional gain", 0.0, 1000.0,
                         state="G_ZVEL_P")
    zvel_i: float = _sim("ZVEL_I", 0.2, "N/m", "vertical-velocity integral gain", 0.0, 1000.0,
                         state="G_ZVEL_I")
    zvel_d: float = _sim("ZVEL_D", 0.0, "N·s²/m", "vertical-velocity derivative gain", 0.0, 1000.0,
                         state="G_ZVEL_D")
    moment_max_nm: float = _sim("ATT_M_MAX", math.inf, "N·m",
                                "limit on |M1|, |M2| (inf: none, the paper)", 0.0, lo_open=True,
                                state="G_M_MAX")
    yaw_moment_max_nm: float = _sim("ATT_MZ_MAX", math.inf, "N·m", "limit on |M3| (inf: none)", 0.0,
                                    lo_open=True, state="G_MZ_MAX")
    anti_windup: int = _sim("ATT_AWU", 0, "bool",
                            "1: clamp each integral term to its output limit", 0, 1, kind=int,
                            state="G_AWU")
    # The attitude controller (control/geometric.py for 1). Its gains are the theorem's two scalars
    # (Lee, Leok, McClamroch 2010: one k_R, one k_Ω for all three axes), chosen so that at small
    # angles it is the paper's roll and pitch PD exactly: there e_R is the rotation-vector error and
    # e_Ω the rate error, so M ≈ −k_R·δ − k_Ω·δω, the roll law's KP·e + KD·(0 − p) with KP = k_R,
    # KD = k_Ω. With Table 3's 0.20 and 0.15 on Table 2's inertia both controllers have the same
    # linearised roll and pitch poles (−1.9 and −4.6 s⁻¹); on yaw (Izz = 2·Ixx) the same scalars give
    # the PID yaw's damping ratio (0.78) at half its natural frequency (2.1 against 4.1 rad/s).
    # 2 is the same paper's SE(3) form: with a horizontal position or velocity target, the thrust
    # and the attitude follow from the outer loop's desired acceleration (control/geometric.py);
    # its position and velocity gains are the outer loop's, shared with 0 and 1.
    controller: int = _sim("ATT_CTRL", 0, "enum",
                           "attitude controller: 0 the paper's PID (section 3), 1 geometric on SO(3) "
                           "(Lee, Leok, McClamroch 2010), 2 its SE(3) form (thrust and attitude from "
                           "the outer loop's acceleration)", 0, 2, kind=int, state="G_CTRL")
    geo_kr: float = _sim("ATT_GEO_KR", 0.20, "N·m/rad",
                         "geometric controller: attitude-error gain k_R (small angles: ATT_ROLL_P)",
                         0.0, 100.0, lo_open=True, state="G_GEO_KR")
    geo_kw: float = _sim("ATT_GEO_KW", 0.15, "N·m·s/rad",
                         "geometric controller: rate-error gain k_Ω (small angles: ATT_ROLL_D)",
                         0.0, 100.0, lo_open=True, state="G_GEO_KW")


@dataclass(frozen=True)
class OuterLoop:
    """Position/velocity loop onto the attitude controller, and the speeds the autopilot flies it at.

    The gains are ours (the paper leaves the loop to 'a complete flight-control system'), sized so the
    loop is several times slower than the paper's sluggish attitude loop; ArduCopter's names for them
    are its position controller's (PSC_*). The speeds are the autopilots', with their defaults: the
    limits (MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_*) bound every target the loop flies, including those of
    OFFBOARD; the auto speeds (MPC_XY_CRUISE, MPC_Z_V_AUTO_*) are those of RTL, DO_REPOSITION and,
    with ArduCopter, GUIDED position targets (WPNAV_*)."""

    xy_p: float = _p("MPC_XY_P", 0.5, "1/s", "horizontal position error → velocity", 0.0, 10.0,
                     state="O_XY_P", ardupilot="PSC_POSXY_P")
    xy_vel_p: float = _p("MPC_XY_VEL_P", 0.8, "1/s", "horizontal velocity error → acceleration",
                         0.0, 10.0, state="O_XY_VEL_P", ardupilot="PSC_VELXY_P")
    xy_vel_max: float = _p("MPC_XY_VEL_MAX", 12.0, "m/s",
                           "horizontal speed limit of every target (ardupilot: not a parameter; "
                           "20 m/s, WPNAV_SPEED's maximum)", 0.0, 50.0, lo_open=True,
                           state="O_XY_VEL_MAX", px4=Name("MPC_XY_VEL_MAX", hi=20.0),
                           defaults={"ardupilot": 20.0})
    z_p: float = _p("MPC_Z_P", 1.0, "1/s", "vertical position error → climb rate", 0.0, 10.0,
                    state="O_Z_P", ardupilot="PSC_POSZ_P")
    tilt_max_deg: float = _p("MPC_TILTMAX_AIR", 20.0, "deg", "tilt limit of the outer loop", 1.0,
                             60.0, state="O_TILT_MAX", to_state="rad",
                             ardupilot=Name("ANGLE_MAX", 100.0, "cdeg", lo=1000.0, kind=int))
    z_vel_max_dn: float = _p("MPC_Z_VEL_MAX_DN", 1.5, "m/s",
                             "descent-rate limit of every target (ardupilot: not a parameter; 5 m/s, "
                             "WPNAV_SPEED_DN's maximum)", 0.0, 20.0, lo_open=True, state="O_ZVEL_DN",
                             px4=Name("MPC_Z_VEL_MAX_DN", lo=0.5, hi=4.0), defaults={"ardupilot": 5.0})
    z_vel_max_up: float = _p("MPC_Z_VEL_MAX_UP", 3.0, "m/s",
                             "climb-rate limit of every target (ardupilot: not a parameter; 10 m/s, "
                             "WPNAV_SPEED_UP's maximum)", 0.0, 20.0, lo_open=True, state="O_ZVEL_UP",
                             px4=Name("MPC_Z_VEL_MAX_UP", lo=0.5, hi=8.0), defaults={"ardupilot": 10.0})
    xy_cruise: float = _p("MPC_XY_CRUISE", 5.0, "m/s",
                          "horizontal speed of RTL, DO_REPOSITION (and ArduCopter's GUIDED position "
                          "targets)", 0.1, 20.0, px4=Name("MPC_XY_CRUISE", lo=3.0),
                          ardupilot=Name("WPNAV_SPEED", 100.0, "cm/s"), defaults={"ardupilot": 10.0})
    z_auto_up: float = _p("MPC_Z_V_AUTO_UP", 3.0, "m/s",
                          "climb rate of RTL and DO_REPOSITION (ardupilot: also of takeoff and "
                          "GUIDED position targets)", 0.1, 10.0, px4=Name("MPC_Z_V_AUTO_UP", lo=0.5, hi=8.0),
                          ardupilot=Name("WPNAV_SPEED_UP", 100.0, "cm/s"), defaults={"ardupilot": 2.5})
    z_auto_dn: float = _p("MPC_Z_V_AUTO_DN", 1.5, "m/s",
                          "descent rate of RTL, DO_REPOSITION and of landing above 10 m (ardupilot: "
                          "also of GUIDED position targets)", 0.1, 5.0,
                          px4=Name("MPC_Z_V_AUTO_DN", lo=0.5, hi=4.0),
                          ardupilot=Name("WPNAV_SPEED_DN", 100.0, "cm/s"))
    land_speed: float = _p("MPC_LAND_SPEED", 0.7, "m/s", "descent rate of the last metres of a landing",
                           0.3, 5.0, px4=Name("MPC_LAND_SPEED", lo=0.6),
                           ardupilot=Name("LAND_SPEED", 100.0, "cm/s", hi=200.0, kind=int),
                           defaults={"ardupilot": 0.5})
    xy_vel_i: float = _p("MPC_XY_VEL_I_ACC", 0.0, "1/s²",
                         "horizontal velocity error integral → acceleration (what holds position "
                         "against wind and drag; 0 in the paper airframe, which has no air)", 0.0, 60.0,
                         state="O_XY_VEL_I", ardupilot="PSC_VELXY_I")
    takeoff_speed: float = _p("MPC_TKO_SPEED", 1.5, "m/s",
                              "climb rate during takeoff (ardupilot: WPNAV_SPEED_UP)", 1.0, 5.0)


@dataclass(frozen=True)
class Navigation:
    """Where the autopilot flies on its own: takeoff altitude, RTL altitude, acceptance radius."""

    takeoff_alt_m: float = _p("MIS_TAKEOFF_ALT", 2.5, "m",
                              "px4: takeoff altitude above the ground, and the least a NAV_TAKEOFF "
                              "climbs (MAVSDK's set_takeoff_altitude writes it)", 0.0, 80.0)
    return_alt_m: float = _p("RTL_RETURN_ALT", 60.0, "m",
                             "RTL first climbs to this height above home, if lower", 0.0, 3000.0,
                             px4=Name("RTL_RETURN_ALT", hi=150.0),
                             ardupilot=Name("RTL_ALT", 100.0, "cm", lo=200.0, kind=int),
                             defaults={"ardupilot": 15.0})
    acceptance_radius_m: float = _p("NAV_ACC_RAD", 10.0, "m",
                                    "a point counts as reached within this horizontal distance "
                                    "(RTL starts its descent there)", 0.05, 200.0,
                                    ardupilot=Name("WPNAV_RADIUS", 100.0, "cm", hi=1000.0),
                                    defaults={"ardupilot": 2.0})
    alt_radius_m: float = _p("NAV_MC_ALT_RAD", 0.8, "m",
                             "px4: a mission waypoint's altitude counts as reached within this",
                             0.05, 10.0)
    dist_1wp_m: float = _p("MIS_DIST_1WP", 900.0, "m",
                           "px4: a mission whose first waypoint is this far from home is not flown "
                           "(0: no check)", 0.0, 10000.0, ardupilot=None)
    dist_wps_m: float = _p("MIS_DIST_WPS", 900.0, "m",
                           "px4: a mission with two waypoints this far apart is not flown (0: no check)",
                           0.0, 10000.0, ardupilot=None)
    takeoff_land_req: int = _p("MIS_TKO_LAND_REQ", 0, "enum",
                               "px4: a mission needs 0 nothing, 1 a takeoff, 2 a landing, 3 both, 4 both "
                               "or neither", 0, 4, kind=int, ardupilot=None)
    mis_restart: int = _p("MIS_RESTART", 0, "enum",
                          "ardupilot: re-entering AUTO 0 resumes the mission, 1 restarts it", 0, 1,
                          kind=int, px4=None, ardupilot=SAME)


@dataclass(frozen=True)
class Setpoints:
    """How MAVLink setpoints map onto the controller (docs/sitl.md, Setpoints)."""

    thrust_mode: int = _p("ATT_THR_MODE", 0, "enum",
                          "SET_ATTITUDE_TARGET thrust: 0 collective (·T_max), 1 climb rate "
                          "(ardupilot default; GUID_OPTIONS bit 3 is the same switch)", 0, 1, kind=int,
                          ardupilot=(Name("ATT_THR_MODE"),
                                     Name("GUID_OPTIONS", unit="bitmask", lo=0, hi=2**31 - 1,
                                          encode=_guid_options_encode, decode=_guid_options_decode)),
                          defaults={"ardupilot": 1})
    zvel_max_dn: float = _sim("ZVEL_MAX_DN", 2.0, "m/s", "descent rate at thrust 0 (climb-rate mode)",
                              0.0, 20.0, lo_open=True)
    zvel_max_up: float = _sim("ZVEL_MAX_UP", 2.0, "m/s", "climb rate at thrust 1 (climb-rate mode)",
                              0.0, 20.0, lo_open=True)
    offboard_loss_s: float = _p("COM_OF_LOSS_T", 1.0, "s",
                                "setpoint lifetime: px4 falls back to Hold after this long without one; "
                                "ardupilot (GUID_TIMEOUT) stops a velocity or attitude target, holds "
                                "a position target", 0.0, 60.0, lo_open=True,
                                ardupilot=Name("GUID_TIMEOUT", lo=0.1, hi=5.0), defaults={"ardupilot": 3.0})


@dataclass(frozen=True)
class Landing:
    """Land detection, automatic disarming and the touchdown report (docs/sitl.md, "Landing").

    ArduCopter's land detector has fixed thresholds in its code. SIM_HARD_LAND is the simulator's
    own: neither autopilot has an impact detector.
    """

    disarm_land_s: float = _p("COM_DISARM_LAND", 2.0, "s",
                              "disarm this long after landing is detected (<= 0: never); ardupilot "
                              "(DISARM_DELAY) disarms at once in LAND", -1.0, 127.0,
                              px4=Name("COM_DISARM_LAND", hi=20.0),
                              ardupilot=Name("DISARM_DELAY", lo=0.0, kind=int), defaults={"ardupilot": 10.0})
    disarm_preflight_s: float = _p("COM_DISARM_PRFLT", 10.0, "s",
                                   "px4: disarm if armed this long without taking off (<= 0: never)",
                                   -1.0, 60.0)
    z_vel_max: float = _p("LNDMC_Z_VEL_MAX", 0.25, "m/s",
                          "px4 land detector: |vertical speed| below this counts as not moving", 0.0,
                          10.0, lo_open=True)
    trigger_s: float = _p("LNDMC_TRIG_TIME", 1.0, "s",
                          "px4 land detector: how long the landed conditions must hold", 0.1, 10.0)
    hard_landing_m_s: float = _sim("SIM_HARD_LAND", 1.5, "m/s",
                                   "touchdown speed above which a hard landing is reported", 0.0,
                                   50.0, lo_open=True)


_FAILURE_DOC = ("the simulated {}'s failure, MAVLink's FAILURE_TYPE: 0 none, 1 off, 2 stuck, 3 "
                "garbage, 4 wrong, 5 slow, 6 delayed, 7 intermittent (docs/estimation.md)")


def _disable_name(name: str) -> Name:
    """ArduPilot SITL's SIM_*_DISABLE: 1 is the unit off (FAILURE_TYPE 1), 0 working."""
    return Name(name, unit="bool", lo=0, hi=1, kind=int, encode=lambda t: 1 if t == 1 else 0,
                decode=lambda v: 1 if v else 0)


@dataclass(frozen=True)
class Sensors:
    """The simulated sensors (docs/estimation.md): what the vehicle's IMU, barometer, GNSS receiver
    and magnetometer are, as opposed to what the filter assumes of them (Estimator). Defaults from
    the datasheets named in docs/estimation.md (TDK ICM-42688-P, TE MS5611, u-blox M8N, Isentek
    IST8310) where they give the figure; ours (said so there) where they do not."""

    enabled: int = _sim("SIM_SENSORS", 0, "bool",
                        "1: simulated sensors and the EKF in the loop; 0: perfect sensors, the truth "
                        "(the paper)", 0, 1, kind=int, state="K_SENSORS")
    truth_control: int = _sim("SIM_EST_TRUTH", 0, "bool",
                              "with SIM_SENSORS 1: 1 flies on the truth (the filter runs beside), 0 on "
                              "the filter's estimate", 0, 1, kind=int, state="K_EST_TRUTH")
    seed: int = _sim("SIM_SEED", 0, "", "seed of the sensors' random streams", 0, 2**31 - 1,
                     kind=int, state="K_SEED", aux=True)
    gyro_noise: float = _sim("SIM_GYR_NOISE", 4.9e-5, "rad/s/√Hz", "gyro white-noise density", 0.0,
                             0.1, state="K_GYR_ND", aux=True)
    gyro_bias_rw: float = _sim("SIM_GYR_RW", 2.0e-5, "rad/s/√s", "gyro bias random walk", 0.0, 0.1,
                               state="K_GYR_RW", aux=True)
    gyro_bias_on: float = _sim("SIM_GYR_BIAS", 1.0e-3, "rad/s", "gyro turn-on bias (1σ per axis)",
                               0.0, 0.5, state="K_GYR_B0", aux=True)
    gyro_scale: float = _sim("SIM_GYR_SCALE", 0.005, "", "gyro scale-factor error (reading = "
                             "(1 + this)·rate)", -0.1, 0.1, state="K_GYR_SCALE", aux=True)
    acc_noise: float = _sim("SIM_ACC_NOISE", 6.9e-4, "m/s²/√Hz", "accelerometer white-noise density",
                            0.0, 1.0, state="K_ACC_ND", aux=True)
    acc_bias_rw: float = _sim("SIM_ACC_RW", 1.0e-4, "m/s²/√s", "accelerometer bias random walk",
                              0.0, 1.0, state="K_ACC_RW", aux=True)
    acc_bias_on: float = _sim("SIM_ACC_BIAS", 0.02, "m/s²",
                              "accelerometer turn-on bias (1σ per axis)", 0.0, 2.0, state="K_ACC_B0", aux=True)
    acc_scale: float = _sim("SIM_ACC_SCALE", 0.005, "", "accelerometer scale-factor error", -0.1, 0.1,
                            state="K_ACC_SCALE", aux=True)
    baro_noise: float = _sim("SIM_BARO_NOISE", 0.1, "m", "barometric altitude noise (1σ)", 0.0, 10.0,
                             state="K_BARO_NOISE", aux=True)
    baro_drift: float = _sim("SIM_BARO_DRIFT", 0.01, "m/√s", "barometric altitude random-walk drift",
                             0.0, 1.0, state="K_BARO_DRIFT", aux=True)
    baro_rate: float = _sim("SIM_BARO_RATE", 50.0, "Hz", "barometer sample rate", 1.0, 1000.0,
                            state="K_BARO_STEPS", aux=True, to_state="period")
    gps_rate: float = _sim("SIM_GPS_RATE", 10.0, "Hz", "GNSS fix rate", 1.0, 20.0,
                           state="K_GPS_STEPS", aux=True, to_state="period")
    gps_delay_s: float = _sim("SIM_GPS_DELAY", 0.11, "s", "GNSS latency: a fix arrives this long "
                              "after the instant it describes", 0.0, 0.3, state="K_GPS_LAG", aux=True,
                              to_state="steps")
    gps_h_noise: float = _sim("SIM_GPS_H_NOISE", 0.5, "m", "GNSS horizontal position noise (1σ per "
                              "axis)", 0.0, 50.0, state="K_GPS_H", aux=True)
    gps_v_noise: float = _sim("SIM_GPS_V_NOISE", 0.8, "m", "GNSS vertical position noise (1σ)", 0.0,
                              50.0, state="K_GPS_V", aux=True)
    gps_vel_noise: float = _sim("SIM_GPS_VEL_NSE", 0.05, "m/s", "GNSS velocity noise (1σ per "
                                "axis)", 0.0, 10.0, state="K_GPS_VEL", aux=True)
    gps_sats: int = _sim("SIM_GPS_NSATS", 12, "", "satellites the receiver reports", 0, 40, kind=int,
                         state="K_GPS_SATS", aux=True)
    gps_hdop: float = _sim("SIM_GPS_HDOP", 0.8, "", "horizontal dilution of precision reported", 0.0,
                           99.0, state="K_GPS_HDOP", aux=True)
    gps_vdop: float = _sim("SIM_GPS_VDOP", 1.2, "", "vertical dilution of precision reported", 0.0,
                           99.0, state="K_GPS_VDOP", aux=True)
    mag_noise: float = _sim("SIM_MAG_NOISE", 0.003, "gauss", "magnetometer noise (1σ per axis)", 0.0,
                            1.0, state="K_MAG_NOISE", aux=True)
    mag_rate: float = _sim("SIM_MAG_RATE", 50.0, "Hz", "magnetometer sample rate", 1.0, 1000.0,
                           state="K_MAG_STEPS", aux=True, to_state="period")
    mag_decl_deg: float = _sim("SIM_MAG_DEC", 3.3, "deg", "magnetic declination at home (east "
                               "positive)", -180.0, 180.0, state="K_MAG_DEC", aux=True, to_state="rad")
    mag_incl_deg: float = _sim("SIM_MAG_INC", 63.5, "deg", "magnetic inclination at home (down "
                               "positive)", -90.0, 90.0, state="K_MAG_INC", aux=True, to_state="rad")
    fail_gyro: int = _sim("SIM_FAIL_GYRO", 0, "enum", _FAILURE_DOC.format("gyro"), 0, 7, kind=int,
                          state="FAIL_GYRO", aux=True)
    fail_accel: int = _sim("SIM_FAIL_ACCEL", 0, "enum", _FAILURE_DOC.format("accelerometer"), 0, 7,
                           kind=int, state="FAIL_ACCEL", aux=True)
    fail_mag: int = _sim("SIM_FAIL_MAG", 0, "enum", _FAILURE_DOC.format("magnetometer"), 0, 7,
                         kind=int, state="FAIL_MAG", aux=True)
    fail_baro: int = _p("SIM_FAIL_BARO", 0, "enum", _FAILURE_DOC.format("barometer"), 0, 7, kind=int,
                        state="FAIL_BARO", aux=True,
                        ardupilot=(Name("SIM_FAIL_BARO"), _disable_name("SIM_BARO_DISABLE")))
    fail_gps: int = _p("SIM_FAIL_GPS", 0, "enum", _FAILURE_DOC.format("GNSS receiver"), 0, 7,
                       kind=int, state="FAIL_GPS", aux=True,
                       ardupilot=(Name("SIM_FAIL_GPS"), _disable_name("SIM_GPS_DISABLE")))
    mag_strength: float = _sim("SIM_MAG_STR", 0.48, "gauss", "magnetic field strength at home", 0.0,
                               2.0, lo_open=True, state="K_MAG_STR", aux=True)


@dataclass(frozen=True)
class Estimator:
    """The filter's tuning (docs/estimation.md): what the EKF assumes of the sensors, by PX4's EKF2
    names and defaults (v1.15) and ArduCopter's EK3 names and defaults (4.5). Noises are per sample,
    as EKF2 takes them: the variance of a delta angle over dt is (EKF2_GYR_NOISE·dt)²."""

    gyro_noise: float = _p("EKF2_GYR_NOISE", 0.015, "rad/s", "gyro noise for covariance prediction",
                           0.0001, 0.1, state="F_GYR_NOISE", aux=True, ardupilot="EK3_GYRO_P_NSE")
    acc_noise: float = _p("EKF2_ACC_NOISE", 0.35, "m/s²", "accelerometer noise for covariance "
                          "prediction", 0.01, 1.0, state="F_ACC_NOISE", aux=True, ardupilot="EK3_ACC_P_NSE")
    gyro_bias_noise: float = _p("EKF2_GYR_B_NOISE", 0.001, "rad/s²", "process noise of the gyro "
                                "bias", 0.0, 0.01, state="F_GYR_B_NOISE", aux=True, ardupilot="EK3_GBIAS_P_NSE")
    acc_bias_noise: float = _p("EKF2_ACC_B_NOISE", 0.003, "m/s³", "process noise of the "
                               "accelerometer bias", 0.0, 0.1, state="F_ACC_B_NOISE", aux=True,
                               px4=Name("EKF2_ACC_B_NOISE", hi=0.01), ardupilot="EK3_ABIAS_P_NSE",
                               defaults={"ardupilot": 0.02})
    gyro_bias_init: float = _p("EKF2_GBIAS_INIT", 0.1, "rad/s", "1σ gyro switch-on bias the filter "
                               "starts with", 0.0, 0.2, state="F_GBIAS_INIT", aux=True)
    acc_bias_init: float = _p("EKF2_ABIAS_INIT", 0.2, "m/s²", "1σ accelerometer switch-on bias the "
                              "filter starts with", 0.0, 0.5, state="F_ABIAS_INIT", aux=True)
    angle_init: float = _p("EKF2_ANGERR_INIT", 0.1, "rad", "1σ attitude uncertainty the filter "
                           "starts with", 0.0, 0.5, state="F_ANG_INIT", aux=True)
    gps_pos_noise: float = _p("EKF2_GPS_P_NOISE", 0.5, "m", "GNSS position measurement noise", 0.01,
                              10.0, state="F_GPS_P_NOISE", aux=True, ardupilot="EK3_POSNE_M_NSE")
    gps_vel_noise: float = _p("EKF2_GPS_V_NOISE", 0.3, "m/s", "GNSS velocity measurement noise",
                              0.01, 5.0, state="F_GPS_V_NOISE", aux=True, ardupilot="EK3_VELNE_M_NSE")
    baro_noise: float = _p("EKF2_BARO_NOISE", 3.5, "m", "barometric altitude measurement noise",
                           0.01, 15.0, state="F_BARO_NOISE", aux=True, ardupilot="EK3_ALT_M_NSE",
                           defaults={"ardupilot": 2.0})
    mag_noise: float = _p("EKF2_MAG_NOISE", 0.05, "gauss", "magnetometer measurement noise", 0.001,
                          1.0, state="F_MAG_NOISE", aux=True, ardupilot="EK3_MAG_M_NSE")
    gps_delay_ms: float = _p("EKF2_GPS_DELAY", 110.0, "ms", "GNSS delay the filter assumes: it fuses "
                             "a fix on the horizon this far back", 0.0, 300.0, state="F_GPS_LAG", aux=True,
                             to_state="ms_steps")
    gps_pos_gate: float = _p("EKF2_GPS_P_GATE", 5.0, "SD", "innovation gate of GNSS position", 1.0,
                             100.0, state="F_GPS_P_GATE", aux=True,
                             ardupilot=Name("EK3_POS_I_GATE", 100.0, "%", kind=int))
    gps_vel_gate: float = _p("EKF2_GPS_V_GATE", 5.0, "SD", "innovation gate of GNSS velocity", 1.0,
                             100.0, state="F_GPS_V_GATE", aux=True,
                             ardupilot=Name("EK3_VEL_I_GATE", 100.0, "%", kind=int))
    baro_gate: float = _p("EKF2_BARO_GATE", 5.0, "SD", "innovation gate of barometric height", 1.0,
                          100.0, state="F_BARO_GATE", aux=True,
                          ardupilot=Name("EK3_HGT_I_GATE", 100.0, "%", kind=int))
    mag_gate: float = _p("EKF2_MAG_GATE", 3.0, "SD", "innovation gate of the magnetometer", 1.0,
                         100.0, state="F_MAG_GATE", aux=True,
                         ardupilot=Name("EK3_MAG_I_GATE", 100.0, "%", kind=int))


@dataclass(frozen=True)
class Manual:
    """How the sticks (MANUAL_CONTROL, RC_CHANNELS_OVERRIDE) fly the manual modes (docs/sitl.md,
    "Manual control"): the autopilots' names and defaults (PX4 v1.15 mc_pos_control and
    mc_rate_control parameters, ArduCopter 4.5). ArduCopter's lean angle is ANGLE_MAX (the outer
    loop's tilt limit) and its climb rate PILOT_SPEED_UP/DN; PX4's climb rate is MPC_Z_VEL_MAX_UP/DN."""

    tilt_max_deg: float = _p("MPC_MAN_TILT_MAX", 35.0, "deg",
                             "px4: tilt at full roll/pitch stick in Stabilized and Altitude", 1.0, 70.0)
    yaw_rate_deg_s: float = _p("MPC_MAN_Y_MAX", 150.0, "deg/s",
                               "yaw rate at full yaw stick (not Acro)", 0.0, 400.0,
                               ardupilot=Name("PILOT_Y_RATE", lo=1.0, hi=500.0),
                               defaults={"ardupilot": 202.5})
    vel_manual_m_s: float = _p("MPC_VEL_MANUAL", 10.0, "m/s",
                               "horizontal speed at full stick in Position (ardupilot: LOITER)", 0.2, 20.0,
                               px4=Name("MPC_VEL_MANUAL", lo=3.0),
                               ardupilot=Name("LOIT_SPEED", 100.0, "cm/s", lo=20.0, hi=3500.0),
                               defaults={"ardupilot": 12.5})
    pos_mode: int = _p("MPC_POS_MODE", 4, "enum",
                       "px4 Position's stick mapping: 0 direct velocity (MPC_VEL_MANUAL), 3 smoothed "
                       "velocity (flown as 0), 4 acceleration based (MPC_ACC_HOR, MPC_JERK_MAX, a drag "
                       "that settles at MPC_VEL_MANUAL and brakes); 1, 2 fly as 0", 0, 4, kind=int)
    acc_hor_m_s2: float = _p("MPC_ACC_HOR", 3.0, "m/s²",
                             "px4: Position's stick acceleration (MPC_POS_MODE 4)", 2.0, 15.0)
    jerk_max_m_s3: float = _p("MPC_JERK_MAX", 8.0, "m/s³",
                              "px4: Position's jerk limit (MPC_POS_MODE 4)", 0.5, 500.0)
    hold_dz: float = _p("MPC_HOLD_DZ", 0.1, "norm",
                        "px4: stick deadzone of Position and Altitude (fraction of the half range)",
                        0.0, 1.0)
    xy_expo: float = _p("MPC_XY_MAN_EXPO", 0.6, "norm", "px4: horizontal stick expo (0 linear, 1 cubic)",
                        0.0, 1.0)
    z_expo: float = _p("MPC_Z_MAN_EXPO", 0.6, "norm", "px4: throttle stick expo (0 linear, 1 cubic)",
                       0.0, 1.0)
    yaw_expo: float = _p("MPC_YAW_EXPO", 0.6, "norm", "px4: yaw stick expo (0 linear, 1 cubic)", 0.0, 1.0)
    pilot_speed_up_m_s: float = _p("PILOT_SPEED_UP", 2.5, "m/s",
                                   "ardupilot: climb rate at full throttle (ALT_HOLD, LOITER)", 0.5, 5.0,
                                   px4=None, ardupilot=Name("PILOT_SPEED_UP", 100.0, "cm/s"))
    pilot_speed_dn_m_s: float = _p("PILOT_SPEED_DN", 0.0, "m/s",
                                   "ardupilot: descent rate at zero throttle (0: PILOT_SPEED_UP)", 0.0, 5.0,
                                   px4=None, ardupilot=Name("PILOT_SPEED_DN", 100.0, "cm/s"))
    thr_dz_pwm: float = _p("THR_DZ", 100.0, "PWM",
                           "ardupilot: throttle deadzone above and below mid-stick (ALT_HOLD, LOITER)",
                           0.0, 300.0, px4=None, ardupilot=Name("THR_DZ", kind=int))
    rp_dz_pwm: float = _p("RC1_DZ", 20.0, "PWM", "ardupilot: roll and pitch stick deadzone", 0.0, 200.0,
                          px4=None, ardupilot=(Name("RC1_DZ", kind=int), Name("RC2_DZ", kind=int)))
    yaw_dz_pwm: float = _p("RC4_DZ", 20.0, "PWM", "ardupilot: yaw stick deadzone", 0.0, 200.0, px4=None,
                           ardupilot=Name("RC4_DZ", kind=int))
    acro_roll_deg_s: float = _p("MC_ACRO_R_MAX", 720.0, "deg/s",
                                "Acro roll rate at full stick (ardupilot: roll and pitch)", 0.0, 1800.0,
                                ardupilot=Name("ACRO_RP_RATE", lo=1.0),
                                defaults={"ardupilot": 360.0})
    acro_pitch_deg_s: float = _p("MC_ACRO_P_MAX", 720.0, "deg/s",
                                 "px4: Acro pitch rate at full stick", 0.0, 1800.0)
    acro_yaw_deg_s: float = _p("MC_ACRO_Y_MAX", 540.0, "deg/s", "Acro yaw rate at full stick", 0.0,
                               1800.0, ardupilot=Name("ACRO_Y_RATE", lo=1.0),
                               defaults={"ardupilot": 202.5})
    acro_expo: float = _p("MC_ACRO_EXPO", 0.69, "norm", "Acro roll/pitch expo", 0.0, 1.0,
                          ardupilot=Name("ACRO_RP_EXPO", hi=0.95), defaults={"ardupilot": 0.3})
    acro_expo_y: float = _p("MC_ACRO_EXPO_Y", 0.69, "norm", "Acro yaw expo", 0.0, 1.0,
                            ardupilot=Name("ACRO_Y_EXPO", hi=0.95), defaults={"ardupilot": 0.0})
    acro_trainer: int = _p("ACRO_TRAINER", 2, "enum",
                           "ardupilot ACRO: 0 off, 1 self-levelling, 2 self-levelling and lean limited "
                           "to ANGLE_MAX", 0, 2, kind=int, px4=None, ardupilot=SAME)
    manthr_min: float = _p("MPC_MANTHR_MIN", 0.08, "norm",
                           "px4: collective thrust at zero throttle in Stabilized", 0.0, 1.0)
    acro_superexpo: float = _p("MC_ACRO_SUPEXPO", 0.7, "norm", "px4: Acro roll/pitch super-expo",
                               0.0, 0.95)
    acro_superexpo_y: float = _p("MC_ACRO_SUPEXPOY", 0.7, "norm", "px4: Acro yaw super-expo", 0.0, 0.95)
    loss_s: float = _p("COM_RC_LOSS_T", 0.5, "s",
                       "manual input counts as lost this long after the last stick message", 0.0,
                       35.0, lo_open=True, ardupilot=Name("RC_FS_TIMEOUT", lo=0.1, hi=10.0),
                       defaults={"ardupilot": 1.0})
    override_s: float = _p("RC_OVERRIDE_TIME", 3.0, "s",
                           "ardupilot: an RC override (RC_CHANNELS_OVERRIDE, MANUAL_CONTROL) holds this "
                           "long after its message", 0.1, 120.0, px4=None, ardupilot=SAME)
    in_mode: int = _p("COM_RC_IN_MODE", 3, "enum",
                      "px4: stick source: 0 RC (RC_CHANNELS_OVERRIDE) only, 1 joystick (MANUAL_CONTROL) "
                      "only, 2 either with fallback, 3 the first seen, 4 none", 0, 4, kind=int)
    map_roll: int = _p("RC_MAP_ROLL", 1, "channel", "RC_CHANNELS_OVERRIDE channel of the roll stick",
                       1, 18, kind=int, ardupilot="RCMAP_ROLL")
    map_pitch: int = _p("RC_MAP_PITCH", 2, "channel", "RC_CHANNELS_OVERRIDE channel of the pitch stick",
                        1, 18, kind=int, ardupilot="RCMAP_PITCH")
    map_throttle: int = _p("RC_MAP_THROTTLE", 3, "channel",
                           "RC_CHANNELS_OVERRIDE channel of the throttle stick", 1, 18, kind=int,
                           ardupilot="RCMAP_THROTTLE")
    map_yaw: int = _p("RC_MAP_YAW", 4, "channel", "RC_CHANNELS_OVERRIDE channel of the yaw stick",
                      1, 18, kind=int, ardupilot="RCMAP_YAW")


@dataclass(frozen=True)
class Failsafe:
    """The manual-input and GCS-link failsafes (docs/sitl.md, "Failsafes"): what each autopilot
    does when stick input or the ground station goes quiet, with its names and defaults (PX4 v1.15
    commander, ArduCopter 4.5). The manual-input timeouts are Manual's COM_RC_LOSS_T / RC_FS_TIMEOUT."""

    rc_loss_act: int = _p("NAV_RCL_ACT", 2, "enum",
                          "px4: on manual-input loss 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm",
                          1, 6, kind=int)
    rc_loss_except: int = _p("COM_RCL_EXCEPT", 0, "bitmask",
                             "px4: no manual-input failsafe in bit 0 Mission, 1 Hold/Takeoff/Land/Return, "
                             "2 Offboard", 0, 31, kind=int)
    fs_thr_enable: int = _p("FS_THR_ENABLE", 1, "enum",
                            "ardupilot: on manual-input loss 0 nothing, 1 RTL, 3 LAND, 4 SmartRTL or RTL, "
                            "5 SmartRTL or LAND, 6 RTL, 7 BRAKE or LAND", 0, 7, kind=int, px4=None,
                            ardupilot=SAME)
    dl_loss_act: int = _p("NAV_DLL_ACT", 0, "enum",
                          "px4: on GCS link loss 0 nothing, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm",
                          0, 6, kind=int)
    dl_loss_except: int = _p("COM_DLL_EXCEPT", 0, "bitmask",
                             "px4: no GCS-link failsafe in bit 0 Mission, 1 Hold, 2 Offboard", 0, 7, kind=int)
    dl_loss_s: float = _p("COM_DL_LOSS_T", 10.0, "s",
                          "the GCS link counts as lost this long after the GCS's last heartbeat "
                          "(ardupilot: its last message)", 1.0, 300.0, lo_open=False,
                          px4=Name("COM_DL_LOSS_T", lo=5.0, hi=300.0),
                          ardupilot=Name("FS_GCS_TIMEOUT", lo=2.0, hi=120.0), defaults={"ardupilot": 5.0})
    fs_gcs_enable: int = _p("FS_GCS_ENABLE", 0, "enum",
                            "ardupilot: on GCS link loss 0 nothing, 1 RTL, 3 SmartRTL or RTL, 4 SmartRTL "
                            "or LAND, 5 LAND, 6 RTL", 0, 7, kind=int, px4=None, ardupilot=SAME)
    gcs_sysid: int = _p("SYSID_MYGCS", 255, "sysid",
                        "ardupilot: the system id whose messages keep the GCS link alive", 1, 255,
                        kind=int, px4=None, ardupilot=SAME)
    action_delay_s: float = _p("COM_FAIL_ACT_T", 5.0, "s",
                               "px4: Hold this long before a failsafe's action (0: at once)", 0.0, 25.0)
    ekf_thresh: float = _p("FS_EKF_THRESH", 0.8, "",
                           "ardupilot: the EKF failsafe's threshold on the filter's variances (the square "
                           "roots of its test ratios, as EKF_STATUS_REPORT); 0 off", 0.0, 1.0, px4=None,
                           ardupilot=SAME)
    ekf_action: int = _p("FS_EKF_ACTION", 1, "enum",
                         "ardupilot: on the EKF failsafe 1 LAND, 2 ALT_HOLD, 3 LAND even in the modes "
                         "that need no position", 1, 3, kind=int, px4=None, ardupilot=SAME)


@dataclass(frozen=True)
class Geofence:
    """The geofence (docs/sitl.md, "Geofence"): the uploaded fence list and the circle and ceiling
    about home, with each autopilot's names and defaults (PX4 v1.15 navigator, ArduCopter 4.5 AC_Fence)."""

    action: int = _p("GF_ACTION", 2, "enum",
                     "px4: on a breach 0 nothing, 1 warn, 2 Hold, 3 Return, 4 Terminate, 5 Land", 0, 5,
                     kind=int)
    max_hor_m: float = _p("GF_MAX_HOR_DIST", 0.0, "m",
                          "largest horizontal distance from home (0: none; ardupilot: FENCE_TYPE bit 1)",
                          0.0, 10000.0, ardupilot=Name("FENCE_RADIUS", lo=30.0),
                          defaults={"ardupilot": 300.0})
    max_ver_m: float = _p("GF_MAX_VER_DIST", 0.0, "m",
                          "largest height above home (0: none; ardupilot: FENCE_TYPE bit 0)", 0.0, 1000.0,
                          ardupilot=Name("FENCE_ALT_MAX", lo=10.0), defaults={"ardupilot": 100.0})
    enable: int = _p("FENCE_ENABLE", 0, "bool", "ardupilot: 1 the fence is on", 0, 1, kind=int, px4=None,
                     ardupilot=SAME)
    types: int = _p("FENCE_TYPE", 7, "bitmask",
                    "ardupilot: 1 ceiling (FENCE_ALT_MAX), 2 circle (FENCE_RADIUS), 4 the uploaded "
                    "polygons and circles", 0, 15, kind=int, px4=None, ardupilot=SAME)
    fence_action: int = _p("FENCE_ACTION", 1, "enum",
                           "ardupilot: on a breach 0 report, 1 RTL or LAND, 2 LAND, 3 SmartRTL or RTL, "
                           "4 BRAKE or LAND, 5 SmartRTL or LAND", 0, 5, kind=int, px4=None, ardupilot=SAME)


@dataclass(frozen=True)
class Orbit:
    """Circling a point (docs/sitl.md, "Orbit and CIRCLE"): PX4's DO_ORBIT limits and default yaw
    (mc_pos_control), ArduCopter's CIRCLE mode."""

    radius_max_m: float = _p("MC_ORBIT_RAD_MAX", 1000.0, "m", "px4: largest DO_ORBIT radius", 1.0, 10000.0)
    yaw_mode: int = _p("MC_ORBIT_YAW_MOD", 0, "enum",
                       "px4: DO_ORBIT yaw when param3 is not given: 0 front to centre, 1 initial "
                       "heading, 2 uncontrolled, 3 front tangent, 4 RC", 0, 4, kind=int)
    circle_radius_m: float = _p("CIRCLE_RADIUS", 10.0, "m", "ardupilot: CIRCLE's radius (0: turn on the spot)",
                                0.0, 2000.0, px4=None, ardupilot=Name("CIRCLE_RADIUS", 100.0, "cm"))
    circle_rate_deg_s: float = _p("CIRCLE_RATE", 20.0, "deg/s",
                                  "ardupilot: CIRCLE's turn rate, positive clockwise", -90.0, 90.0,
                                  px4=None, ardupilot=SAME)


@dataclass(frozen=True)
class RallyPoints:
    """Where RTL goes when rally points are stored (docs/sitl.md, "Rally points")."""

    rtl_type: int = _p("RTL_TYPE", 0, "enum",
                       "px4: RTL to 0 the closest of home and the rally points, 1 the closest rally "
                       "point, 2 home, 3 as 0", 0, 3, kind=int)
    include_home: int = _p("RALLY_INCL_HOME", 1, "bool",
                           "ardupilot: home counts as a rally point for RTL", 0, 1, kind=int, px4=None,
                           ardupilot=SAME)
    limit_km: float = _p("RALLY_LIMIT_KM", 0.3, "km",
                         "ardupilot: a closest rally point farther than this loses to a closer home "
                         "(0: no limit)", 0.0, 1000.0, px4=None, ardupilot=SAME)


@dataclass(frozen=True)
class Air:
    """The air (model/aerodynamics.py, model/environment.py; docs/environment.md): body drag on the
    air-relative velocity, and the wind in ArduPilot SITL's terms (SIM_WIND_*), with Dryden
    turbulence and scheduled 1-cosine gusts. The paper airframe has no drag, so wind moves it not."""

    drag_lin_xy: float = _sim("SIM_DRAG_LIN_XY", 0.0, "N·s/m",
                              "linear body drag along body x and y (quaternion body only)", 0.0, 100.0,
                              state="K_DRAG_LIN_XY", aux=True)
    drag_lin_z: float = _sim("SIM_DRAG_LIN_Z", 0.0, "N·s/m",
                             "linear body drag along body z (quaternion body only)", 0.0, 100.0,
                             state="K_DRAG_LIN_Z", aux=True)
    drag_quad_xy: float = _sim("SIM_DRAG_QUAD_XY", 0.0, "N·s²/m²",
                               "quadratic body drag along body x and y (½ρ·Cd·A)", 0.0, 100.0,
                               state="K_DRAG_QUAD_XY", aux=True)
    drag_quad_z: float = _sim("SIM_DRAG_QUAD_Z", 0.0, "N·s²/m²",
                              "quadratic body drag along body z (½ρ·Cd·A)", 0.0, 100.0,
                              state="K_DRAG_QUAD_Z", aux=True)
    wind_speed: float = _sim("SIM_WIND_SPD", 0.0, "m/s", "steady wind speed (ArduPilot SITL's)",
                             0.0, 100.0, state="K_WIND_SPD")
    wind_dir_deg: float = _sim("SIM_WIND_DIR", 180.0, "deg",
                               "direction the wind comes FROM (true, ArduPilot SITL's)", -360.0, 360.0,
                               state="K_WIND_DIR", aux=True, to_state="rad")
    wind_dir_z_deg: float = _sim("SIM_WIND_DIR_Z", 0.0, "deg",
                                 "vertical direction of the wind (ArduPilot SITL's: positive blows "
                                 "upward)", -90.0, 90.0, state="K_WIND_DIR_Z", aux=True, to_state="rad")
    wind_turb: float = _sim("SIM_WIND_TURB", 0.0, "m/s",
                            "random wind variation, its standard deviation (SIM_TURB_MODEL 0)",
                            0.0, 50.0, state="K_WIND_TURB")
    wind_tc_s: float = _sim("SIM_WIND_TC", 5.0, "s",
                            "time constant over which a change of the steady wind takes effect "
                            "(ArduPilot SITL's; at least 0.1 s)", 0.0, 3600.0, state="K_WIND_TC", aux=True)
    wind_profile: int = _sim("SIM_WIND_T", 1, "enum",
                             "how the steady wind varies with height h above home (ArduPilot SITL's): "
                             "0 × √(h/SIM_WIND_T_ALT) below SIM_WIND_T_ALT, 1 the same at every height, "
                             "2 + (h − SIM_WIND_T_ALT)·SIM_WIND_T_COEF", 0, 2, kind=int,
                             state="K_WIND_T", aux=True, defaults={"ardupilot": 0})
    wind_profile_alt_m: float = _sim("SIM_WIND_T_ALT", 60.0, "m",
                                     "height at which the profiled wind has its full speed (SIM_WIND_T "
                                     "0, 2)", 0.0, 10000.0, lo_open=True, state="K_WIND_T_ALT", aux=True)
    wind_profile_coef: float = _sim("SIM_WIND_T_COEF", 0.01, "1/s",
                                    "wind speed gained per metre above SIM_WIND_T_ALT (lost below), "
                                    "SIM_WIND_T 2", -10.0, 10.0, state="K_WIND_T_COEF", aux=True)
    turb_model: int = _sim("SIM_TURB_MODEL", 0, "enum",
                           "turbulence: 0 ArduPilot SITL's (SIM_WIND_TURB), 1 Dryden (MIL-F-8785C, "
                           "intensity from SIM_WIND_SPD)", 0, 1, kind=int, state="K_TURB_MODEL", aux=True)
    gust_speed: float = _sim("SIM_GUST_SPD", 0.0, "m/s",
                             "peak of a 1-cosine gust; setting it (or SIM_GUST_DIR, SIM_GUST_T) "
                             "starts one", 0.0, 50.0, state="K_GUST_SPD")
    gust_dir_deg: float = _sim("SIM_GUST_DIR", 0.0, "deg", "direction the gust comes FROM (true)",
                               -360.0, 360.0, state="K_GUST_DIR", aux=True, to_state="rad")
    gust_time_s: float = _sim("SIM_GUST_T", 2.0, "s", "duration of the 1-cosine gust", 0.0, 600.0,
                              lo_open=True, state="K_GUST_T", aux=True)
    wind_seed: int = _sim("SIM_WIND_SEED", 0, "", "seed of the turbulence's random streams", 0,
                          2**31 - 1, kind=int, state="K_WIND_SEED", aux=True)

    @property
    def has_drag(self) -> bool:
        return any((self.drag_lin_xy, self.drag_lin_z, self.drag_quad_xy, self.drag_quad_z))

    @property
    def has_wind(self) -> bool:
        return any((self.wind_speed, self.wind_turb, self.gust_speed))


@dataclass(frozen=True)
class Battery:
    """The battery (model/battery.py; docs/environment.md), and each autopilot's thresholds and
    failsafe actions on it (autopilot/battery_failsafe.py): PX4's on the remaining charge, ArduCopter's
    on the voltage."""

    capacity_ah: float = _sim("SIM_BATT_CAP_AH", 0.0, "Ah",
                              "battery capacity (0: no battery model, an ideal supply)", 0.0, 1000.0,
                              state="K_BATT_CAP")
    cells: int = _sim("SIM_BATT_CELLS", 4, "", "LiPo cells in series", 1, 14, kind=int,
                      state="K_BATT_CELLS", aux=True)
    resistance_ohm: float = _sim("SIM_BATT_RES", 0.03, "Ω", "the pack's internal resistance", 0.0,
                                 10.0, state="K_BATT_RES", aux=True)
    efficiency: float = _sim("SIM_BATT_EFF", 0.7, "", "motors' and ESCs' efficiency: shaft power / "
                             "electrical power", 0.05, 1.0, state="K_BATT_EFF", aux=True)
    low_thr: float = _p("BAT_LOW_THR", 0.15, "", "px4: remaining charge of the low warning", 0.12,
                        0.5)
    crit_thr: float = _p("BAT_CRIT_THR", 0.07, "", "px4: remaining charge of the critical failsafe",
                         0.05, 0.25)
    emergency_thr: float = _p("BAT_EMERGEN_THR", 0.05, "",
                              "px4: remaining charge of the emergency failsafe", 0.03, 0.1)
    low_action: int = _p("COM_LOW_BAT_ACT", 0, "enum",
                         "px4: 0 warn, 1 return (critical and emergency), 2 land, 3 return at "
                         "critical, land at emergency", 0, 3, kind=int)
    low_volt: float = _p("BATT_LOW_VOLT", 10.5, "V",
                         "ardupilot: voltage of the low failsafe, BATT_LOW_TIMER (10 s) below (0: off)",
                         0.0, 100.0, px4=None, ardupilot=SAME)
    crit_volt: float = _p("BATT_CRT_VOLT", 0.0, "V", "ardupilot: voltage of the critical failsafe "
                          "(0: off)", 0.0, 100.0, px4=None, ardupilot=SAME)
    fs_low_act: int = _p("BATT_FS_LOW_ACT", 0, "enum",
                         "ardupilot: low failsafe action: 0 none, 1 land, 2 RTL, 3 SmartRTL or RTL, "
                         "4 SmartRTL or land, 5 terminate", 0, 5, kind=int, px4=None, ardupilot=SAME)
    fs_crt_act: int = _p("BATT_FS_CRT_ACT", 0, "enum", "ardupilot: critical failsafe action (as "
                         "BATT_FS_LOW_ACT)", 0, 5, kind=int, px4=None, ardupilot=SAME)


@dataclass(frozen=True)
class Failures:
    """Motor failures the physics reads (model/actuators.py; docs/environment.md): ArduPilot SITL's
    SIM_ENGINE_FAIL / SIM_ENGINE_MUL, and PX4's switch for MAV_CMD_INJECT_FAILURE
    (autopilot/motor_failures.py). The mixer knows of none of them."""

    engine_fail: int = _sim("SIM_ENGINE_FAIL", 0, "bitmask",
                            "motors degraded to SIM_ENGINE_MUL of their thrust: bit k is motor k + 1 "
                            "(1 front, 2 left, 3 back, 4 right)", 0, 15, kind=int, state="K_ENGINE_FAIL")
    engine_mul: float = _sim("SIM_ENGINE_MUL", 1.0, "", "thrust fraction of the motors SIM_ENGINE_FAIL "
                             "names", 0.0, 1.0, state="K_ENGINE_MUL")
    injection: int = _p("SYS_FAILURE_EN", 0, "bool",
                        "px4: 1 accepts MAV_CMD_INJECT_FAILURE", 0, 1, kind=int)


LINK_SLOTS = 4  # links 0..3 (in --mavlink order; by default gcs 0, api 1) have SIM_LNKn_* parameters
LINK_PARAMS = (  # SIM_LNKn_<suffix>: the link impairment's field (mavlink/impairment.py Direction), the
    # parameter's value per unit of the field, its unit, upper limit, default and meaning
    ("LOSS", "loss", 100.0, "%", 100.0, 0.0, "independent loss (Gilbert-Elliott: the good state's)"),
    ("GE_P", "ge_p", 100.0, "%", 100.0, 0.0, "Gilbert-Elliott bursts: chance per datagram of good to bad"),
    ("GE_R", "ge_r", 100.0, "%", 100.0, 100.0, "Gilbert-Elliott bursts: chance per datagram of bad to good"),
    ("DELAY", "delay_s", 1000.0, "ms", 60000.0, 0.0, "latency added to every datagram"),
    ("JITTER", "jitter_s", 1000.0, "ms", 60000.0, 0.0, "latency varied by up to this either way"),
    ("DUP", "dup", 100.0, "%", 100.0, 0.0, "share of datagrams delivered twice"),
    ("RATE", "rate", 1.0, "B/s", 1e7, 0.0, "bytes per second the link carries, with a queue (0: no cap)"),
)


def link_param(n: int, suffix: str) -> str:
    return f"SIM_LNK{n}_{suffix}"


Links = dataclasses.make_dataclass(
    "Links",
    [(f"link{n}_{suffix.lower()}", float,
      _sim(link_param(n, suffix), default, unit, f"link {n}, both directions: {doc}", 0.0, hi))
     for n in range(LINK_SLOTS) for suffix, _, _, unit, hi, default, doc in LINK_PARAMS],
    frozen=True)
Links.__doc__ = """Link impairment by parameter, as ArduPilot SITL's SIM_* (docs/sitl.md, "Bad links on
purpose"): SIM_LNKn_* set link n's impairment, both directions, at run time (autopilot/runner.py
applies a PARAM_SET; reading one gives the link's down direction as it is)."""


def wind_without_effect(config: Config) -> str | None:
    """Why a wind set on this vehicle moves it not (None: it does, or none is set): the paper's
    equations are drag-free, and the Euler-angle body has no air at all."""
    if not config.air.has_wind:
        return None
    if not config.plant.body:
        return "Wind has no effect: SIM_BODY 0 has no drag"
    if not config.air.has_drag:
        return "Wind has no effect: SIM_DRAG_* all 0"
    return None


@dataclass(frozen=True)
class Config:
    """Everything that defines one vehicle's physics and control, in the simulator's units."""

    plant: Plant = field(default_factory=Plant)
    gains: Gains = field(default_factory=Gains)
    outer: OuterLoop = field(default_factory=OuterLoop)
    nav: Navigation = field(default_factory=Navigation)
    setpoints: Setpoints = field(default_factory=Setpoints)
    landing: Landing = field(default_factory=Landing)
    manual: Manual = field(default_factory=Manual)
    failsafe: Failsafe = field(default_factory=Failsafe)
    geofence: Geofence = field(default_factory=Geofence)
    orbit: Orbit = field(default_factory=Orbit)
    rally: RallyPoints = field(default_factory=RallyPoints)
    air: Air = field(default_factory=Air)
    battery: Battery = field(default_factory=Battery)
    failures: Failures = field(default_factory=Failures)
    links: Links = field(default_factory=Links)
    sensors: Sensors = field(default_factory=Sensors)
    estimator: Estimator = field(default_factory=Estimator)
    # The quantities set by name (a file, a TOML table, PARAM_SET): for_personality keeps them.
    user_set: frozenset[str] = field(default=frozenset(), compare=False, repr=False)

    def replace_param(self, name: str, value: float) -> Config:
        """A copy with one parameter (by the simulator's name, in its unit) changed; raises
        ConfigError if invalid."""
        spec = PARAMS.get(name.upper())
        if spec is None:
            raise ConfigError(f"unknown parameter {name!r}")
        return self._with(spec, spec.check(value, key=name), user_set=self.user_set | {spec.name})

    def get_param(self, name: str) -> float:
        spec = PARAMS[name.upper()]
        return getattr(getattr(self, spec.group), spec.field)

    def for_personality(self, personality: str) -> Config:
        """This config with the personality's defaults (WPNAV_SPEED's 10 m/s for ardupilot, …) for
        every quantity whose default differs between the two and that was not set by name."""
        config = self
        for spec in PARAMS.values():
            if spec.defaults and spec.name not in self.user_set:
                config = config._with(spec, spec.default_for(personality))
        return config

    def _with(self, spec: ParamSpec, value: float, **kw: Any) -> Config:
        group = getattr(self, spec.group)
        return dataclasses.replace(self, **{spec.group: dataclasses.replace(group, **{spec.field: value})}, **kw)


# ---------------------------------------------------------------------------------------------
# The registry of parameters, derived from the dataclass declarations above.


def _check(value: Any, key: str, lo: float, hi: float, lo_open: bool, kind: type, unit: str,
           finite: bool) -> float:
    """value as the right type, or ConfigError naming the key and the reason."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{key}: expected a number, got {type(value).__name__} {value!r}")
    if math.isnan(value):
        raise ConfigError(f"{key}: NaN is not a valid value")
    if kind is int:
        if math.isinf(value) or value != int(value):
            raise ConfigError(f"{key}: expected a whole number, got {value!r}")
        value = int(value)
    else:
        value = float(value)
    too_low = value <= lo if lo_open else value < lo
    if too_low or value > hi:
        lo_txt = f"{'>' if lo_open else '≥'} {lo:g}"
        raise ConfigError(f"{key}: {value!r} is out of range (must be {lo_txt} and ≤ {hi:g} {unit})")
    if finite and math.isinf(value):
        raise ConfigError(f"{key}: must be finite")
    return value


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
    aux: bool  # that column is the auxiliary record's
    to_state: str  # "", "rad", "steps", "ms_steps" or "period": the conversion on the way there
    defaults: dict[str, float]  # per personality, where it differs from `default`

    def state_value(self, value: Any, dt: float) -> Any:
        """The value as the physics reads it (SI, radians, whole ticks); elementwise on a numpy
        array of values (a Monte-Carlo's samples)."""
        if self.to_state == "rad":
            return value * _RAD_PER_DEG
        if self.to_state == "ms_steps":
            value = value / 1000.0
        if self.to_state in ("steps", "ms_steps"):
            return round(value / dt) if isinstance(value, (int, float)) else (value / dt).round()
        if self.to_state == "period":
            ticks = 1.0 / (value * dt)
            return max(1, round(ticks)) if isinstance(value, (int, float)) else ticks.round().clip(1)
        return value

    def default_for(self, personality: str) -> float:
        return self.defaults.get(personality, self.default)

    def check(self, value: Any, key: str | None = None) -> float:
        """Return the value as the right type, or raise ConfigError naming the key and the reason."""
        return _check(value, key or self.name, self.lo, self.hi, self.lo_open, self.kind, self.unit,
                      finite=self.kind is float and not math.isinf(self.default))


@dataclass(frozen=True)
class ParamName:
    """A name a personality lists, bound to its quantity: the value under this name, its unit, its
    range, and the conversion to and from the simulator's value."""

    name: str
    spec: ParamSpec
    scale: float
    unit: str
    lo: float
    hi: float
    lo_open: bool
    kind: type
    encode: Callable[[float], float] | None
    decode: Callable[[float], float] | None

    def to_name(self, value: float) -> float:
        """The simulator's value as this name gives it."""
        v = self.encode(value) if self.encode else value * self.scale
        return int(round(v)) if self.kind is int and math.isfinite(v) else v

    def check(self, value: Any, key: str | None = None) -> float:
        """A value under this name, checked in its unit, as the simulator's value (ConfigError if
        either range refuses it)."""
        key = key or self.name
        value = _check(value, key, self.lo, self.hi, self.lo_open, self.kind, self.unit,
                       finite=self.spec.kind is float and not math.isinf(self.spec.default))
        si = self.decode(value) if self.decode else value / self.scale
        return self.spec.check(self.spec.kind(si) if self.spec.kind is int else si, key=key)

    def get(self, config: Config) -> float:
        return self.to_name(config.get_param(self.spec.name))


_GROUPS = {"plant": Plant, "gains": Gains, "outer": OuterLoop, "nav": Navigation,
           "setpoints": Setpoints, "landing": Landing,
           "manual": Manual, "failsafe": Failsafe,
           "geofence": Geofence, "orbit": Orbit, "rally": RallyPoints,
           "air": Air, "battery": Battery, "failures": Failures, "links": Links,
           "sensors": Sensors, "estimator": Estimator}


def _bind(spec: ParamSpec, n: Name) -> ParamName:
    inherit_lo, inherit_hi = n.lo is None, n.hi is None
    return ParamName(
        n.name, spec, n.scale, n.unit or spec.unit,
        spec.lo * n.scale if inherit_lo else n.lo, spec.hi * n.scale if inherit_hi else n.hi,
        spec.lo_open and inherit_lo, n.kind or spec.kind, n.encode, n.decode,
    )


def _names(spec: ParamSpec, declared: Any) -> tuple[ParamName, ...]:
    if declared is None:
        return ()
    if declared == SAME:
        declared = spec.name
    if isinstance(declared, (str, Name)):
        declared = (declared,)
    return tuple(_bind(spec, Name(n) if isinstance(n, str) else n) for n in declared)


def _build_registry() -> tuple[dict[str, ParamSpec], dict[str, dict[str, ParamName]]]:
    specs: dict[str, ParamSpec] = {}
    names: dict[str, dict[str, ParamName]] = {p: {} for p in PERSONALITIES}
    for group, cls in _GROUPS.items():
        for f in dataclasses.fields(cls):
            m = f.metadata
            spec = specs[m["param"]] = ParamSpec(
                m["param"], group, f.name, m["unit"], m["doc"], m["lo"], m["hi"], m["lo_open"],
                m["kind"], f.default, m["uncertainty"], m["state"], m["aux"], m["to_state"], m["defaults"],
            )
            for personality in PERSONALITIES:
                for n in _names(spec, m["names"][personality]):
                    names[personality][n.name] = n
    return specs, names


def _validate() -> None:
    """Every name fits MAVLink's 16 characters and means one thing in every personality; every
    personality's default passes its own name's range."""
    seen: dict[str, ParamName] = {}
    for personality, table in NAMES.items():
        for name, n in table.items():
            assert len(name) <= 16, name
            assert seen.setdefault(name, n) == n, f"{name} means two things"
            n.check(n.to_name(n.spec.default_for(personality)))
    for spec in PARAMS.values():
        # The simulator's name, where a personality lists it, names this quantity there.
        assert all(t[spec.name].spec is spec for t in NAMES.values() if spec.name in t), spec.name
        for personality in PERSONALITIES:
            spec.check(spec.default_for(personality))


PARAMS, NAMES = _build_registry()
"""PARAMS: every quantity, by the simulator's name (PX4's where PX4 has one), in declaration order.
NAMES[personality]: the names that personality lists, in declaration order (the PARAM index)."""
_validate()
ANY_NAME: dict[str, ParamName] = {n: b for table in NAMES.values() for n, b in table.items()}
"""Every name of either personality."""

STATE_PARAMS: tuple[ParamSpec, ...] = tuple(s for s in PARAMS.values()
                                            if s.state is not None and not s.aux)
"""The parameters the physics reads from the row, in declaration order: the record's PARAMS
section."""
AUX_PARAMS: tuple[ParamSpec, ...] = tuple(s for s in PARAMS.values() if s.state is not None and s.aux)
"""The parameters the physics reads from the auxiliary record: its PARAMS_AUX section."""


def iter_params(config: Config) -> Iterator[tuple[ParamSpec, float]]:
    for spec in PARAMS.values():
        yield spec, getattr(getattr(config, spec.group), spec.field)


def by_name(name: str, personality: str | None = None) -> ParamName | None:
    """A parameter by one of its names: the personality's (None: either personality's)."""
    return (ANY_NAME if personality is None else NAMES[personality]).get(name.upper())


def suggest(name: str, personality: str | None = None) -> str:
    """ " (did you mean X?)" for the closest known name, or ""."""
    close = difflib.get_close_matches(name.upper(), ANY_NAME if personality is None else NAMES[personality], n=1)
    return f" (did you mean {close[0]}?)" if close else ""


# ---------------------------------------------------------------------------------------------
# Presets and TOML


def paper() -> Config:
    """The paper's vehicle: Table 2 plant, Table 3 gains, ideal actuators, no limits."""
    return Config()


def realistic() -> Config:
    """The paper's vehicle with real actuators: rotor-speed limits, 30 ms lag, 10 ms delay,
    moment limits with anti-windup, the quaternion body, valid at every attitude, body drag
    (docs/environment.md) and the velocity integral that holds position against it, and a 4S
5 Ah battery, and simulated
    sensors with the EKF in the loop."""
    return Config(
        plant=Plant(omega_limit=1, motor_tau_s=0.03, motor_delay_s=0.01, body=1),
        gains=Gains(moment_max_nm=1.5, yaw_moment_max_nm=0.3, anti_windup=1),
        outer=OuterLoop(xy_vel_i=0.4),
        air=Air(drag_lin_xy=0.10, drag_lin_z=0.10, drag_quad_xy=0.03, drag_quad_z=0.06),
        battery=Battery(capacity_ah=5.0),
        sensors=Sensors(enabled=1),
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
    """Apply a {NAME: value} table (names case-insensitive) onto config: the simulator's names in
    its units, or either personality's names in theirs (WPNAV_SPEED = 500 is 5 m/s)."""
    for key, value in table.items():
        name, at = key.upper(), f"{where}.{key}"
        if name in PARAMS:
            config = config.replace_param(name, PARAMS[name].check(value, key=at))
        elif name in ANY_NAME:
            n = ANY_NAME[name]
            config = config.replace_param(n.spec.name, n.check(value, key=at))
        else:
            raise ConfigError(f"{at}: unknown parameter{suggest(name)}")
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
