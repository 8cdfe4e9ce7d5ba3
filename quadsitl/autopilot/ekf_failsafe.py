"""ArduCopter 4.5's EKF failsafe, for the ardupilot personality with simulated sensors
(ArduCopter/ekf_check.cpp: Copter::ekf_check, ekf_over_threshold, failsafe_ekf_event).

Ten times a second the filter's variances — the square roots of its innovation test ratios, what
EKF_STATUS_REPORT carries — are compared with FS_EKF_THRESH: over it are two of the magnetometer's
and the velocity's (the velocity counting twice at 2 × the threshold), or the position's and one of
them; and without an absolute position (no GNSS fused for 5 s, autopilot/readings.py: gnss_lost) the
check fails too. Once it has ever passed, ten failing checks in a row (one second; each passing
check takes one back) say "EKF variance" and start the failsafe: armed, in a mode that needs a
position (or with FS_EKF_ACTION 3 in any), the vehicle lands (FS_EKF_ACTION 1, 3) or holds altitude
(2, ALT_HOLD; LAND if the manual-input failsafe is on), saying "EKF Failsafe: changed to <mode> Mode";
already in LAND it goes on landing. When the count is back at zero, "EKF Failsafe Cleared" (the mode
stays, as in ArduCopter). FS_EKF_THRESH 0 switches it off. Not modelled: the yaw reset and lane
switch ArduCopter asks the EKF for on the way, and LAND's 4 s pause before it descends.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.autopilot import readings as rd

CHECK_PERIOD_S = 0.1  # ekf_check runs at 10 Hz
ITERATIONS_MAX = 10  # EKF_CHECK_ITERATIONS_MAX: a second of bad variances
WARNING_PERIOD_S = 30.0  # EKF_CHECK_WARNING_TIME: "EKF variance" at most this often
LAND, ALT_HOLD, LAND_EVEN_STABILIZE = 1, 2, 3  # FS_EKF_ACTION
# The modes whose Mode::requires_GPS() is true in ArduCopter.
REQUIRES_POSITION = frozenset({"AUTO", "GUIDED", "LOITER", "CIRCLE", "RTL", "POSHOLD", "BRAKE", "SMART_RTL"})


def over_threshold(status: rd.FilterStatus, threshold: float) -> bool:
    """Copter::ekf_over_threshold on the filter's variances (√ of its test ratios)."""
    mag, vel, pos = (math.sqrt(status.mag_ratio), math.sqrt(status.vel_ratio), math.sqrt(status.pos_ratio))
    count = int(mag >= threshold)
    count += 2 if vel >= 2.0 * threshold else int(vel >= threshold)
    return (pos >= threshold and count >= 1) or count >= 2


class EkfFailsafe:
    """The EKF failsafe of one vehicle (only the ardupilot personality's with a filter acts)."""

    def __init__(self, vehicle) -> None:
        self.v = vehicle
        self.fail_count = 0
        self.bad_variance = False
        self.has_ever_passed = False
        self.active = False  # failsafe.ekf
        self._acted = False  # AP_Notify::flags.failsafe_ekf: an action was taken
        self._next_t = 0.0
        self._warned_t = -math.inf

    def update(self, t: float) -> None:
        v = self.v
        if v.p.name != "ardupilot" or not v.fleet.flies_on_estimate(v.i) or t + 1e-9 < self._next_t:
            return
        self._next_t = t + CHECK_PERIOD_S
        threshold = v.config.failsafe.ekf_thresh
        if threshold <= 0.0:
            self.fail_count, self.bad_variance = 0, False
            self._cleared()
            return
        status = rd.filter_status(v.fleet, v.i)
        passed = not over_threshold(status, threshold) and not rd.gnss_lost(v.fleet, v.i)
        self.has_ever_passed |= passed
        if not self.has_ever_passed:
            return
        if not passed:
            if not self.bad_variance:
                self.fail_count += 1
                if self.fail_count >= ITERATIONS_MAX:
                    self.fail_count, self.bad_variance = ITERATIONS_MAX, True
                    if t - self._warned_t > WARNING_PERIOD_S:
                        v.emit(M.MAV_SEVERITY_CRITICAL, "EKF variance")
                        self._warned_t = t
                    self._event(t)
        elif self.fail_count > 0:
            self.fail_count -= 1
            if self.bad_variance and self.fail_count == 0:
                self.bad_variance = False
                self._cleared()

    def _event(self, t: float) -> None:
        """Copter::failsafe_ekf_event."""
        v = self.v
        self.active = True
        if not v.armed or v.mode.name == "LAND":
            return
        action = v.config.failsafe.ekf_action
        if v.mode.name not in REQUIRES_POSITION and action != LAND_EVEN_STABILIZE:
            return
        if action != ALT_HOLD or v.failsafe.manual_lost \
                or v.set_mode(v.p.mode("ALT_HOLD"), t) != M.MAV_RESULT_ACCEPTED:
            v.set_mode(v.p.mode(v.p.land_mode), t)
        self._acted = True
        v.emit(M.MAV_SEVERITY_CRITICAL, f"EKF Failsafe: changed to {v.mode.name} Mode")

    def _cleared(self) -> None:
        """Copter::failsafe_ekf_off_event."""
        if not self.active:
            return
        self.active = False
        if self._acted:
            self._acted = False
            self.v.emit(M.MAV_SEVERITY_CRITICAL, "EKF Failsafe Cleared")
