"""Built-in missions, runnable by name: `paper`, `takeoff-land`, `attitude-box`."""

from __future__ import annotations

from quadsitl.scripted.spec import Action, Expectation, Mission, find_action


def _hover_then(segments, start_altitude, settle_s=1.0, rate_hz=50.0):
    """Enter OFFBOARD on a level, altitude-holding stream, then fly the attitude segments."""
    actions = [
        Action("wait_vehicle"),
        # Climb-rate thrust semantics: 0.5 holds altitude, 0.25 is ż = +1 m/s (docs/sitl.md, Setpoints).
        Action("set_param", args={"name": "ATT_THR_MODE", "value": 1}),
        Action("stream", at=0.5, args={"kind": "attitude", "duration": settle_s, "rate_hz": rate_hz,
                                       "thrust": 0.5, "offboard": True}),
    ]
    for seg in segments:
        args = {"kind": "attitude", "rate_hz": rate_hz, "offboard": False, "thrust": 0.5}
        args.update(seg)
        actions.append(Action("stream", args=args))
    return actions


def paper() -> Mission:
    """The paper's section-4 scenario over MAVLink, from a 5 m hover: SET_ATTITUDE_TARGET with the
    quaternion of roll −10°, pitch +10°, yaw +10° and climb-rate thrust 0.25 (ż = +1 m/s), 2 s."""
    step_at = 1.5  # mission time of the step: 0.5 s wait + 1 s of level stream
    actions = _hover_then([{"roll_deg": -10.0, "pitch_deg": 10.0, "yaw_deg": 10.0, "thrust": 0.25,
                            "duration": 2.0}], start_altitude=5.0)
    e = [
        Expectation("roll_deg", near=-9.7, within=0.5, t_from=step_at + 1.9, t_to=step_at + 2.0),
        Expectation("pitch_deg", near=10.5, within=1.0, t_from=step_at + 1.0, t_to=step_at + 2.0),
        Expectation("yaw_deg", near=10.0, within=0.6, t_from=step_at + 1.2, t_to=step_at + 2.0),
        Expectation("vz_m_s", near=1.02, within=0.08, t_from=step_at + 1.0, t_to=step_at + 2.0),
    ]
    return Mission("paper", tuple(actions), tuple(e), timeout_s=10.0, start_altitude=5.0,
                   record_from_s=step_at, paper_metrics=True)


def takeoff_land() -> Mission:
    """Take off to 5 m, hover 5 s, land. The landing checks open their window when `land` starts,
    with the vehicle in the air, so they pass only if it comes down."""
    actions = (
        Action("wait_vehicle"),
        Action("arm"),
        Action("takeoff", args={"altitude": 5.0}),
        Action("wait", args={"duration": 5.0}),
        Action("land", label="land"),
    )
    land, name = find_action(actions, "land")
    e = (
        Expectation("altitude_m", above=4.5, reaches_by=25.0),
        Expectation("landed", equals=True, by=60.0, after=land, after_name=name),
        Expectation("altitude_m", below=0.2, by=60.0, after=land, after_name=name),
    )
    return Mission("takeoff-land", actions, e, timeout_s=60.0)


def attitude_box() -> Mission:
    """Each axis to +10° and −10° in turn, 3 s each, holding altitude (climb-rate thrust 0.5)."""
    segments, expects = [], []
    t = 1.5
    for axis in ("roll", "pitch", "yaw"):
        for sign in (1.0, -1.0):
            seg = {"roll_deg": 0.0, "pitch_deg": 0.0, "yaw_deg": 0.0, "duration": 3.0}
            seg[f"{axis}_deg"] = 10.0 * sign
            segments.append(seg)
            expects.append(Expectation(f"{axis}_deg", near=10.0 * sign, within=1.0,
                                       t_from=t + 2.2, t_to=t + 2.8))
            t += 3.0
    expects.append(Expectation("altitude_m", above=8.0, t_from=1.5, t_to=t))
    return Mission("attitude-box", tuple(_hover_then(segments, 10.0)), tuple(expects),
                   timeout_s=t + 1.0, start_altitude=10.0)


BUILT_IN = {"paper": paper, "takeoff-land": takeoff_land, "attitude-box": attitude_box}
