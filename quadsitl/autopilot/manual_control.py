"""Manual flight: MANUAL_CONTROL (a joystick: QGroundControl's virtual one, MAVSDK's manual_control)
and RC_CHANNELS_OVERRIDE (MAVProxy's `rc`) become stick positions, and a manual mode maps them onto
the vehicle's record row as PX4 and ArduCopter map them (docs/sitl.md, "Manual control").

Sticks are normalised: roll, pitch (forward, nose down, is +1), yaw in [-1, 1]; throttle in [0, 1]
with 0.5 at mid-stick. What each mode makes of them:

- position (PX4 Position, ArduCopter LOITER / POSHOLD): horizontal velocity in the heading frame
  (MPC_VEL_MANUAL / LOIT_SPEED), or with PX4's MPC_POS_MODE 4 (its default) horizontal
  acceleration (stick_acceleration.py); climb rate from the throttle, yaw rate; centred sticks brake
  and hold the position and altitude where the vehicle stopped.
- altitude (Altitude, ALT_HOLD): tilt from the sticks (MPC_MAN_TILT_MAX / ANGLE_MAX), climb rate,
  yaw rate.
- stabilized (Stabilized and PX4 MANUAL, STABILIZE): tilt, yaw rate, throttle to collective thrust
  through the hover thrust at mid-stick.
- acro (Acro, ACRO): body rates (MC_ACRO_* / ACRO_RP_RATE, ACRO_Y_RATE); collective thrust from
  the throttle. On the quaternion body (SIM_BODY 1) they are the kernel's body-rate setpoint, whose
  reference and attitude law are quaternions (control/quat_rates.py): loops and flips fly through
  every attitude. On the Euler body they are integrated into the attitude reference here, along
  the Euler kinematics, and its pitch stays inside an envelope below ±90°
  (ACRO_ENVELOPE_MARGIN_DEG under SIM_TILT_GUARD), said once by STATUSTEXT each time it is reached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from quadsitl.core import record as rec
from quadsitl.autopilot import setpoints as sp
from quadsitl.autopilot.stick_acceleration import StickAccelerationXY

JOYSTICK, RC = "joystick", "rc"
INT16_MAX = 32767  # MANUAL_CONTROL: an axis not given
RC_IGNORE, RC_RELEASE = 65535, 0  # RC_CHANNELS_OVERRIDE: keep the channel as it is / release it
RC_UNUSED = 65535  # RC_CHANNELS: a channel that carries nothing
PWM_MIN, PWM_MID, PWM_MAX = 1000.0, 1500.0, 2000.0  # every channel's calibration (RCn_MIN/TRIM/MAX)
PWM_VALID = (800, 2200)  # values outside are refused
ACRO_ENVELOPE_MARGIN_DEG = 10.0  # Acro's pitch reference stays this far inside SIM_TILT_GUARD
ACRO_BALANCE = 1.0  # ArduCopter's ACRO_BAL_ROLL/PITCH default: self-levelling rate per rad of lean
REJECT_REPORT_S = 1.0
# Centred sticks brake first and hold where the vehicle has slowed below these (PX4's
# MPC_HOLD_MAX_XY / MPC_HOLD_MAX_Z defaults), so the hold point is where it stops, not where the
# stick was let go.
HOLD_MAX_XY_M_S, HOLD_MAX_Z_M_S = 0.8, 0.6


NO_CHANNELS = (RC_UNUSED,) * 18  # RC_CHANNELS without sticks in use

class StickRejected(ValueError):
    """A stick message with a value outside its range; the message says which."""


@dataclass(frozen=True)
class Sticks:
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    throttle: float = 0.5


def from_manual_control(msg) -> Sticks:
    """MANUAL_CONTROL: x pitch (forward +), y roll, r yaw in [-1000, 1000], z throttle in [0, 1000]
    (PX4 mavlink_receiver and ArduPilot's handle_manual_control read it the same way); an axis at
    INT16_MAX is not given (centred)."""
    def axis(name: str, value: int, lo: int, centre: float, scale: float) -> float:
        if value == INT16_MAX:
            return centre
        if not lo <= value <= 1000:
            raise StickRejected(f"MANUAL_CONTROL {name} = {value} is outside [{lo}, 1000]")
        return value / scale

    return Sticks(roll=axis("y", msg.y, -1000, 0.0, 1000.0), pitch=axis("x", msg.x, -1000, 0.0, 1000.0),
                  yaw=axis("r", msg.r, -1000, 0.0, 1000.0), throttle=axis("z", msg.z, 0, 0.5, 1000.0))


def rc_channels(msg) -> list[int]:
    """The channel values of RC_CHANNELS_OVERRIDE (1..18; MAVLink 2 carries 9..18)."""
    return [int(getattr(msg, f"chan{k}_raw", RC_IGNORE)) for k in range(1, 19)]


def check_pwm(channels: list[int]) -> None:
    for k, v in enumerate(channels, 1):
        if v not in (RC_IGNORE, RC_RELEASE) and not PWM_VALID[0] <= v <= PWM_VALID[1]:
            raise StickRejected(f"RC_CHANNELS_OVERRIDE chan{k} = {v} is outside {PWM_VALID[0]}..{PWM_VALID[1]}")


def from_pwm(pwm: dict[int, tuple[float, float]], m, t: float, expiry_s: float) -> Sticks:
    """Sticks from the overridden channels (channel → (value, when)) by the RC map; a channel not
    overridden, or whose override is older than expiry_s, is centred (no transmitter exists)."""
    def value(channel: int) -> float:
        v, when = pwm.get(channel, (PWM_MID, -math.inf))
        return v if t - when <= expiry_s else PWM_MID

    def centred(channel: int) -> float:
        return max(-1.0, min(1.0, (value(channel) - PWM_MID) / (PWM_MAX - PWM_MID)))

    throttle = (value(m.map_throttle) - PWM_MIN) / (PWM_MAX - PWM_MIN)
    # Channel 2 high is the stick pulled back (nose up), as on both autopilots' transmitters.
    return Sticks(roll=centred(m.map_roll), pitch=-centred(m.map_pitch), yaw=centred(m.map_yaw),
                  throttle=max(0.0, min(1.0, throttle)))


# --- the stick curves --------------------------------------------------------------------------
def deadzone(v: float, dz: float) -> float:
    """0 within ±dz, then linear to ±1 (PX4 math::deadzone; ArduPilot's RC dead zone the same)."""
    if abs(v) <= dz or dz >= 1.0:
        return 0.0
    return math.copysign((abs(v) - dz) / (1.0 - dz), v)


def expo(v: float, e: float) -> float:
    """(1 − e)·v + e·v³ (PX4 math::expo, ArduCopter's acro expo)."""
    v = max(-1.0, min(1.0, v))
    return (1.0 - e) * v + e * v * v * v


def superexpo(v: float, e: float, g: float) -> float:
    """PX4 math::superexpo: expo, sharpened towards full stick by g."""
    v = max(-1.0, min(1.0, v))
    return expo(v, e) * (1.0 - g) / (1.0 - abs(v) * g)


def _unit_disc(a: float, b: float) -> tuple[float, float]:
    """(a, b) scaled into the unit disc, so a diagonal stick tilts no more than a straight one."""
    n = math.hypot(a, b)
    return (a / n, b / n) if n > 1.0 else (a, b)


class ManualControl:
    """The sticks of one vehicle, and how its manual modes fly them."""

    def __init__(self, vehicle) -> None:
        self.v = vehicle
        self.sticks: Sticks | None = None
        self.source: str | None = None  # where the sticks in use come from
        self.first_source: str | None = None  # PX4 COM_RC_IN_MODE 3 keeps it until reboot
        self.received_t: dict[str, float] = {}  # source → when its last message came
        self._pwm: dict[int, tuple[float, float]] = {}
        self.accepted = 0
        self.rejected = 0
        self._reject_reported_t = -math.inf
        self._flying = False  # the sticks flew the last tick
        self._hold_xy: tuple[float, float] | None = None
        self._hold_z: float | None = None
        self._stick_acc = StickAccelerationXY()
        self._at_envelope = False

    # --- input ----------------------------------------------------------------------------
    def on_manual_control(self, msg, t: float) -> None:
        self._take(JOYSTICK, lambda: from_manual_control(msg), t)

    def on_rc_override(self, msg, t: float) -> None:
        def decode() -> Sticks:
            channels = rc_channels(msg)
            check_pwm(channels)
            for k, v in enumerate(channels, 1):
                if v == RC_RELEASE:
                    self._pwm.pop(k, None)
                elif v != RC_IGNORE:
                    self._pwm[k] = (float(v), t)
            return from_pwm(self._pwm, self.v.config.manual, t, self._override_expiry())
        self._take(RC, decode, t)

    def _override_expiry(self) -> float:
        """ArduPilot: an override expires after RC_OVERRIDE_TIME; PX4 keeps the channels it got."""
        return self.v.config.manual.override_s if self.v.p.name == "ardupilot" else math.inf

    def valid_s(self) -> float:
        """How long sticks stay in use after their message: PX4 COM_RC_LOSS_T; ArduCopter takes
        both kinds as RC overrides, valid RC_OVERRIDE_TIME (there is no receiver behind them)."""
        m = self.v.config.manual
        return m.override_s if self.v.p.name == "ardupilot" else m.loss_s

    def lost_s(self) -> float:
        """How long after the last stick message the manual-input failsafe fires: PX4 COM_RC_LOSS_T;
        ArduCopter RC_FS_TIMEOUT after the overrides have expired."""
        m = self.v.config.manual
        return m.override_s + m.loss_s if self.v.p.name == "ardupilot" else m.loss_s

    def _take(self, source: str, decode, t: float) -> None:
        if not self._source_allowed(source):
            return
        try:
            sticks = decode()
        except StickRejected as exc:
            self.rejected += 1
            if t - self._reject_reported_t >= REJECT_REPORT_S:
                self.v.emit(mavlink.MAV_SEVERITY_WARNING, f"Stick input rejected: {exc} ({self.rejected} so far)")
                self._reject_reported_t = t
            return
        self.accepted += 1
        self.first_source = self.first_source or source
        self.received_t[source] = t
        if self.source in (None, source) or not self.fresh_from(self.source, t):
            self.source = source
        if self.source == source:
            self.sticks = sticks

    def _source_allowed(self, source: str) -> bool:
        """PX4 COM_RC_IN_MODE: 0 RC only, 1 joystick only, 2 either (fallback), 3 the first one seen,
        4 none. ArduCopter takes both as RC overrides."""
        if self.v.p.name != "px4":
            return True
        mode = self.v.config.manual.in_mode
        if mode == 4:
            return False
        if mode == 3:
            return self.first_source in (None, source)
        return mode == 2 or source == (RC if mode == 0 else JOYSTICK)

    # --- state ----------------------------------------------------------------------------
    def fresh_from(self, source: str | None, t: float) -> bool:
        return source is not None and t - self.received_t.get(source, -math.inf) <= self.valid_s()

    def fresh(self, t: float) -> bool:
        """Sticks in use and still valid (valid_s)."""
        return self.sticks is not None and self.fresh_from(self.source, t)

    @property
    def ever_seen(self) -> bool:
        return self.first_source is not None

    def channels(self, t: float) -> tuple[int, ...]:
        """RC_CHANNELS' chan1..chan18 (µs; RC_UNUSED where none): the sticks in use on the RC map's
        channels, and any other channel overridden and not expired. No sticks in use: none
        (NO_CHANNELS)."""
        if not self.fresh(t):
            return NO_CHANNELS
        out = [RC_UNUSED] * 18
        expiry = self._override_expiry()
        for k, (v, when) in self._pwm.items():
            if t - when <= expiry:
                out[k - 1] = round(v)
        m, s = self.v.config.manual, self.sticks
        half = PWM_MAX - PWM_MID
        for channel, value in ((m.map_roll, PWM_MID + half * s.roll), (m.map_pitch, PWM_MID - half * s.pitch),
                               (m.map_yaw, PWM_MID + half * s.yaw),
                               (m.map_throttle, PWM_MIN + (PWM_MAX - PWM_MIN) * s.throttle)):
            out[channel - 1] = round(value)
        return tuple(out)

    def last_input_t(self) -> float:
        return max(self.received_t.values(), default=-math.inf)

    def reset(self) -> None:
        """Stop flying the sticks (the mode changed or they were lost): the next use starts afresh."""
        self._flying = False
        self._hold_xy = self._hold_z = None

    # --- flying ---------------------------------------------------------------------------
    def fly(self, t: float, dt: float) -> bool:
        """Fly the sticks one tick in the current mode; False when the mode takes no sticks or
        there are none (the vehicle then holds as before)."""
        kind = self.v.mode.sticks
        if not kind or not self.v.armed or not self.fresh(t):
            if self._flying:
                self.reset()
                self.v.hold_position()
            return False
        w = self.v.row
        if not self._flying:
            self._start(w)
        getattr(self, "_" + kind)(w, self.sticks, dt)
        return True

    def _start(self, w) -> None:
        self._flying = True
        self._hold_xy = self._hold_z = None
        self._stick_acc.reset((w[rec.VX], w[rec.VY]))
        w[rec.C_PHI], w[rec.C_THETA], w[rec.C_PSI] = w[rec.PHI], w[rec.THETA], w[rec.PSI]
        w[rec.C_P] = w[rec.C_Q] = w[rec.C_R] = 0.0
        self._at_envelope = False

    def _px4(self) -> bool:
        return self.v.p.name == "px4"

    def _yaw_rate(self, s: Sticks) -> float:
        m = self.v.config.manual
        if self._px4():
            stick = expo(deadzone(s.yaw, m.hold_dz), m.yaw_expo)
        else:
            stick = deadzone(s.yaw, m.yaw_dz_pwm / (PWM_MAX - PWM_MID))
        return stick * math.radians(m.yaw_rate_deg_s)

    def _turn(self, w, s: Sticks, dt: float) -> None:
        w[rec.C_PSI] = math.remainder(w[rec.C_PSI] + self._yaw_rate(s) * dt, 2 * math.pi)

    def _climb_rate(self, s: Sticks) -> float:
        """Up is positive (m/s). PX4: throttle as a centred stick with MPC_HOLD_DZ and
        MPC_Z_MAN_EXPO, to MPC_Z_VEL_MAX_UP/DN. ArduCopter (get_pilot_desired_climb_rate): THR_DZ
        about mid-stick, to PILOT_SPEED_UP and PILOT_SPEED_DN (0: PILOT_SPEED_UP)."""
        cfg = self.v.config
        m = cfg.manual
        if self._px4():
            stick = expo(deadzone(2.0 * s.throttle - 1.0, m.hold_dz), m.z_expo)
            return stick * (cfg.outer.z_vel_max_up if stick > 0 else cfg.outer.z_vel_max_dn)
        dz = m.thr_dz_pwm / (PWM_MAX - PWM_MIN)
        down = m.pilot_speed_dn_m_s or m.pilot_speed_up_m_s
        if s.throttle > 0.5 + dz:
            return m.pilot_speed_up_m_s * (s.throttle - 0.5 - dz) / (0.5 - dz)
        if s.throttle < 0.5 - dz:
            return -down * (0.5 - dz - s.throttle) / (0.5 - dz)
        return 0.0

    def _vertical(self, w, s: Sticks) -> int:
        """Climb at the stick's rate, or hold the altitude where the stick was centred; on the
        ground with no climb asked, rest at idle."""
        climb = self._climb_rate(s)
        if climb == 0.0:
            if self._hold_z is None and abs(w[rec.VZ]) < HOLD_MAX_Z_M_S:
                self._hold_z = float(w[rec.Z])
            if self._hold_z is None:  # braking
                w[rec.C_VZ] = 0.0
                return rec.MODE_VEL_Z
            w[rec.C_Z], w[rec.C_VZ] = self._hold_z, 0.0
            return rec.MODE_POS_Z
        self._hold_z = None
        w[rec.C_VZ] = -climb
        return rec.MODE_VEL_Z

    def _grounded(self, climb_mode: int) -> bool:
        """Landed and not asked to climb: idle thrust, as the autopilots keep a landed vehicle."""
        if self.v.landed and (climb_mode == rec.MODE_POS_Z or self.v.row[rec.C_VZ] >= 0.0):
            sp.ground_idle(self.v.row)
            self._hold_z = None
            return True
        return False

    def _tilt(self, w, s: Sticks) -> None:
        """Roll and pitch references from the sticks, the pair scaled into the unit disc:
        MPC_MAN_TILT_MAX (PX4, no deadzone: "direct attitude piloting"), ANGLE_MAX with the
        RC1_DZ/RC2_DZ dead zone (ArduCopter get_pilot_desired_lean_angles)."""
        cfg = self.v.config
        if self._px4():
            roll, pitch, limit = s.roll, s.pitch, cfg.manual.tilt_max_deg
        else:
            dz = cfg.manual.rp_dz_pwm / (PWM_MAX - PWM_MID)
            roll, pitch, limit = deadzone(s.roll, dz), deadzone(s.pitch, dz), cfg.outer.tilt_max_deg
        roll, pitch = _unit_disc(roll, pitch)
        w[rec.C_PHI] = roll * math.radians(limit)
        w[rec.C_THETA] = -pitch * math.radians(limit)  # stick forward: nose down
        w[rec.C_P] = w[rec.C_Q] = w[rec.C_R] = 0.0

    def _thrust(self, w, s: Sticks, linear: bool = False) -> None:
        """Collective thrust from the throttle. linear: 0..1 of T_max (PX4 Acro). Otherwise mid-stick
        gives the hover thrust (PX4 MPC_THR_CURVE 0 from MPC_MANTHR_MIN; ArduCopter's throttle curve
        through MOT_THST_HOVER, here the exact hover thrust, from zero)."""
        plant = self.v.config.plant
        hover = plant.mass_kg * plant.gravity_m_s2 / plant.thrust_max_n
        lo = self.v.config.manual.manthr_min if self._px4() else 0.0
        if linear:
            u = s.throttle
        elif s.throttle < 0.5:
            u = lo + (hover - lo) * s.throttle / 0.5
        else:
            u = hover + (1.0 - hover) * (s.throttle - 0.5) / 0.5
        w[rec.C_THRUST] = max(0.0, min(1.0, u)) * plant.thrust_max_n

    # --- the four kinds of manual mode ----------------------------------------------------
    def _position(self, w, s: Sticks, dt: float) -> None:
        m = self.v.config.manual
        if self._px4():
            fwd, right = (expo(deadzone(a, m.hold_dz), m.xy_expo) for a in (s.pitch, s.roll))
        else:
            dz = m.rp_dz_pwm / (PWM_MAX - PWM_MID)
            fwd, right = deadzone(s.pitch, dz), deadzone(s.roll, dz)
        fwd, right = _unit_disc(fwd, right)
        mode = self._vertical(w, s)
        if self._grounded(mode):
            self._stick_acc.reset((0.0, 0.0))
            return
        c, sn = math.cos(w[rec.PSI]), math.sin(w[rec.PSI])
        north, east = c * fwd - sn * right, sn * fwd + c * right  # the heading frame
        if self._px4() and m.pos_mode == 4:
            mode |= self._accelerate(w, north, east, dt)
        elif fwd == 0.0 and right == 0.0:
            if self._hold_xy is None and math.hypot(w[rec.VX], w[rec.VY]) < HOLD_MAX_XY_M_S:
                self._hold_xy = (float(w[rec.X]), float(w[rec.Y]))
            w[rec.C_VX] = w[rec.C_VY] = 0.0
            if self._hold_xy is None:  # braking
                mode |= rec.MODE_VEL_XY
            else:
                w[rec.C_X], w[rec.C_Y] = self._hold_xy
                mode |= rec.MODE_POS_XY
        else:
            self._hold_xy = None
            w[rec.C_VX], w[rec.C_VY] = m.vel_manual_m_s * north, m.vel_manual_m_s * east
            mode |= rec.MODE_VEL_XY
        w[rec.C_P] = w[rec.C_Q] = w[rec.C_R] = 0.0
        w[rec.C_MODE] = mode
        self._turn(w, s, dt)

    def _accelerate(self, w, north: float, east: float, dt: float) -> int:
        """PX4 MPC_POS_MODE 4: the stick's acceleration integrated into the velocity target, and
        the position locked where that reaches zero (stick_acceleration.py)."""
        cfg = self.v.config
        vel, lock = self._stick_acc.step((north, east), (w[rec.X], w[rec.Y]), cfg.manual,
                                         math.radians(cfg.outer.tilt_max_deg), cfg.plant.gravity_m_s2, dt)
        w[rec.C_VX], w[rec.C_VY] = vel
        if lock is None:
            return rec.MODE_VEL_XY
        w[rec.C_X], w[rec.C_Y] = lock
        return rec.MODE_POS_XY

    def _altitude(self, w, s: Sticks, dt: float) -> None:
        mode = self._vertical(w, s)
        if self._grounded(mode):
            return
        self._tilt(w, s)
        w[rec.C_MODE] = mode
        self._turn(w, s, dt)

    def _stabilized(self, w, s: Sticks, dt: float) -> None:
        self._tilt(w, s)
        self._thrust(w, s)
        w[rec.C_MODE] = rec.MODE_COLLECTIVE
        self._turn(w, s, dt)

    def _acro(self, w, s: Sticks, dt: float) -> None:
        p, q, r = self._acro_rates(w, s)
        self._thrust(w, s, linear=self._px4())
        if self.v.config.plant.body:
            self._acro_quaternion(w, p, q, r)
            return
        phi, theta, psi = float(w[rec.C_PHI]), float(w[rec.C_THETA]), float(w[rec.C_PSI])
        # The Euler kinematics of the body rates, as control/paper_pid.py integrates MODE_RATES.
        sa, ca = math.sin(phi), math.cos(phi)
        tb, sb = math.tan(theta), 1.0 / math.cos(theta)
        phi += dt * (p + sa * tb * q + ca * tb * r)
        theta += dt * (ca * q - sa * r)
        psi = math.remainder(psi + dt * (sa * sb * q + ca * sb * r), 2 * math.pi)
        theta = self._envelope(theta)
        phi = self._lean_limit(phi)
        # Keep the roll reference within half a turn of the roll angle, so the roll law's error is
        # the short way round: a roll through ±180° flies on (the quaternion body reports φ in (−π, π]).
        phi = float(w[rec.PHI]) + math.remainder(phi - float(w[rec.PHI]), 2 * math.pi)
        w[rec.C_PHI], w[rec.C_THETA], w[rec.C_PSI] = phi, theta, psi
        w[rec.C_P], w[rec.C_Q], w[rec.C_R] = p, q, r
        w[rec.C_MODE] = rec.MODE_COLLECTIVE

    def _acro_quaternion(self, w, p: float, q: float, r: float) -> None:
        """The quaternion body: the kernel's body-rate mode moves the attitude reference along the
        rates on quaternions (control/quat_rates.py), through every attitude. ACRO_TRAINER 2 keeps
        the reference's lean within ANGLE_MAX, where its Euler angles are those of a lean."""
        if not self._px4() and self.v.config.manual.acro_trainer == 2:
            limit = math.radians(self.v.config.outer.tilt_max_deg)
            w[rec.C_PHI] = max(-limit, min(limit, float(w[rec.C_PHI])))
            w[rec.C_THETA] = max(-limit, min(limit, float(w[rec.C_THETA])))
        w[rec.C_P], w[rec.C_Q], w[rec.C_R] = p, q, r
        w[rec.C_MODE] = rec.MODE_RATES | rec.MODE_COLLECTIVE

    def _acro_rates(self, w, s: Sticks) -> tuple[float, float, float]:
        """Body rates (rad/s): PX4 superexpo × MC_ACRO_R/P/Y_MAX; ArduCopter expo × ACRO_RP_RATE,
        ACRO_Y_RATE, with ACRO_TRAINER's self-levelling (ACRO_BAL_ROLL/PITCH 1)."""
        m = self.v.config.manual
        pitch_stick = -s.pitch  # stick forward: nose down, a negative pitch rate
        if self._px4():
            rates = (superexpo(s.roll, m.acro_expo, m.acro_superexpo) * m.acro_roll_deg_s,
                     superexpo(pitch_stick, m.acro_expo, m.acro_superexpo) * m.acro_pitch_deg_s,
                     superexpo(s.yaw, m.acro_expo_y, m.acro_superexpo_y) * m.acro_yaw_deg_s)
            return tuple(math.radians(x) for x in rates)
        dz = m.rp_dz_pwm / (PWM_MAX - PWM_MID)
        p = math.radians(expo(deadzone(s.roll, dz), m.acro_expo) * m.acro_roll_deg_s)
        q = math.radians(expo(deadzone(pitch_stick, dz), m.acro_expo) * m.acro_roll_deg_s)
        r = math.radians(expo(deadzone(s.yaw, m.yaw_dz_pwm / (PWM_MAX - PWM_MID)), m.acro_expo_y)
                         * m.acro_yaw_deg_s)
        if m.acro_trainer:
            p -= ACRO_BALANCE * float(w[rec.PHI])
            q -= ACRO_BALANCE * float(w[rec.THETA])
        return p, q, r

    def _lean_limit(self, phi: float) -> float:
        """ArduCopter ACRO_TRAINER 2: the roll reference within ANGLE_MAX."""
        if self._px4() or self.v.config.manual.acro_trainer != 2:
            return phi
        limit = math.radians(self.v.config.outer.tilt_max_deg)
        return max(-limit, min(limit, phi))

    def _envelope(self, theta: float) -> float:
        """The pitch reference within the Acro envelope (ArduCopter ACRO_TRAINER 2: ANGLE_MAX),
        with a STATUSTEXT when it is reached."""
        cfg = self.v.config
        limit_deg = cfg.plant.tilt_guard_deg - ACRO_ENVELOPE_MARGIN_DEG
        trainer = not self._px4() and cfg.manual.acro_trainer == 2
        if trainer:
            limit_deg = min(limit_deg, cfg.outer.tilt_max_deg)
        limit = math.radians(limit_deg)
        if abs(theta) < limit:
            self._at_envelope = False
            return theta
        if not self._at_envelope and not trainer:
            self.v.emit(mavlink.MAV_SEVERITY_WARNING,
                        f"Acro: pitch held at {limit_deg:.0f} deg, the envelope of the Euler attitude reference")
        self._at_envelope = True
        return math.copysign(limit, theta)
