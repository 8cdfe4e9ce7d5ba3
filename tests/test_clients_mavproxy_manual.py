"""MAVProxy's `rc` (RC_CHANNELS_OVERRIDE, resent by MAVProxy once a second) flies the ardupilot
personality's ALT_HOLD and LOITER as ArduCopter maps the sticks; altitudes and headings are read by
pymavlink on a second link."""

from __future__ import annotations

import math
import time

import pytest

from test_clients_mavproxy import _wait_position, ardupilot_with_api, armed_in_guided

pytestmark = [pytest.mark.network, pytest.mark.clients]


def latest_attitude(m):
    """The newest ATTITUDE: what was queued while the test slept is read past first."""
    while m.recv_match(type="ATTITUDE", blocking=False) is not None:
        pass
    return m.recv_match(type="ATTITUDE", blocking=True, timeout=2)


def test_mavproxy_rc_overrides_fly_alt_hold_and_loiter(tmp_path):
    with ardupilot_with_api(tmp_path, "2") as (mp, api, home):
        armed_in_guided(mp)
        mp.send("takeoff 5")
        _wait_position(api, lambda g: g.relative_alt > 4900, 20)
        mp.send("rc 3 1500")
        mp.send("mode ALT_HOLD")
        mp.expect(r"Mode ALT_HOLD|ALT_HOLD>", 15)
        mp.send("rc 3 2000")  # full throttle: PILOT_SPEED_UP, 2.5 m/s
        g = _wait_position(api, lambda g: g.relative_alt > 12000, 15)
        assert g.vz == pytest.approx(-250, abs=10)  # cm/s, down positive
        mp.send("rc 3 1500")
        _wait_position(api, lambda g: abs(g.vz) < 5, 10)
        mp.send("mode LOITER")
        mp.expect(r"Mode LOITER|LOITER>", 15)
        mp.send("rc 4 2000")  # full yaw right: PILOT_Y_RATE, 202.5 deg/s
        time.sleep(1.5)
        assert math.degrees(latest_attitude(api).yawspeed) == pytest.approx(202.5, abs=3.0)
        mp.send("rc 4 1500")
        time.sleep(1.5)
        assert abs(math.degrees(latest_attitude(api).yawspeed)) < 3.0
        assert "ailsafe" not in mp.output()
