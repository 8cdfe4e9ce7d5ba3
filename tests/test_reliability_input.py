"""Hostile and broken input, through the sans-I/O core in memory: each kind is refused (or, for a
slightly non-unit quaternion, normalised), counted per kind, and reported by STATUSTEXT, by
NAMED_VALUE_INT and in SYS_STATUS; valid setpoints among the garbage are still applied."""

from __future__ import annotations

import math
import struct

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as M
from pymavlink.generator.mavcrc import x25crc

from quadsitl.core import record as rec
from quadsitl.mavlink.protocol import Link
from tools.fuzz import Target, mutate, seeds
from quadsitl.autopilot.health import KINDS
from quadsitl.autopilot.loopback import Loopback
from quadsitl.autopilot.simulator import SimOptions, Simulator

UNIT_Q = (1.0, 0.0, 0.0, 0.0)


def hover_net(count: int = 1, **kw):
    sim = Simulator(SimOptions(start_altitude_m=5, count=count, **kw), [Link("api")])
    net = Loopback(sim)
    return sim, net, net.peer(0)


def attitude(thrust=0.5, q=UNIT_Q, mask=0b111, target=(1, 1)):
    return M.MAVLink_set_attitude_target_message(0, *target, mask, q, 0.0, 0.0, 0.0, thrust)


def offboard(sim, peer):
    peer.send(attitude())
    peer.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0))
    assert sim.vehicles[0].mode.name == "OFFBOARD"


def frame(msg_id: int, payload: bytes, crc_extra: int = 0) -> bytes:
    head = bytes([0xFD, len(payload), 0, 0, 0, 255, 190]) + msg_id.to_bytes(3, "little") + payload
    crc = x25crc(head[1:])
    crc.accumulate(bytes([crc_extra]))
    return head + struct.pack("<H", crc.crc)


def statustexts(peer) -> list[str]:
    """STATUSTEXTs with MAVLink 2 chunks (same id) joined."""
    out, chunks = [], {}
    for m in peer.take("STATUSTEXT"):
        if m.id == 0:
            out.append(m.text)
        else:
            chunks.setdefault(m.id, []).append(m.text)
    return out + ["".join(c) for c in chunks.values()]


def named_values(peer) -> dict[str, int]:
    return {m.name: m.value for m in peer.take("NAMED_VALUE_INT")}


def hostile(peer) -> dict[str, int]:
    """Send one batch of every kind; returns the counts each kind must show."""
    good = attitude().pack(M.MAVLink(None, 255, 190))
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    peer.send_bytes(bytes(bad_crc))
    peer.send_bytes(good[:-3])  # truncated
    peer.send_bytes(bytes(range(1, 64)))  # no MAVLink magic anywhere: one bad fragment
    peer.send_bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(M.MAVLink(None, 255, 190),
                                                                        force_mavlink1=True))
    peer.send_bytes(frame(12345, b"\x01\x02"))  # a message id no dialect has
    for thrust, q in ((math.nan, UNIT_Q), (math.inf, UNIT_Q), (1.5, UNIT_Q), (-0.1, UNIT_Q),
                      (0.5, (0.0, 0.0, 0.0, 0.0)), (0.5, (2.0, 0.0, 0.0, 0.0)), (0.5, (1e38, 1e38, 0, 0))):
        peer.send(attitude(thrust, q, mask=0b111))
    peer.send(attitude(target=(7, 1)))  # another system
    peer.send(attitude(target=(1, 5)))  # another component
    peer.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 0, math.nan, 0, 0, 0, 0, 0, 0))
    peer.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 99, 99, 0, 0, 0, 0))
    peer.send(M.MAVLink_param_set_message(1, 1, b"SIM_MASS", -1.0, M.MAV_PARAM_TYPE_REAL32))
    peer.send(M.MAVLink_param_set_message(1, 1, b"ATT_ROLL_P", math.nan, M.MAV_PARAM_TYPE_REAL32))
    return {"BAD_CRC": 1, "BAD_FRAME": 2, "MAVLINK1": 1, "UNKNOWN_ID": 1, "SP_REJECT": 7, "WRONG_TGT": 2,
            "CMD_REJECT": 2, "PARAM_REJ": 2}


def test_every_kind_is_counted_and_reported_over_mavlink():
    sim, net, peer = hover_net()
    offboard(sim, peer)
    mass = sim.vehicles[0].config.plant.mass_kg
    expected = hostile(peer)
    said = statustexts(peer)  # the immediate answers
    peer.take()
    net.run(1.0)  # the 1 Hz report falls on t = 1 s
    assert named_values(peer) == expected
    assert {k: n for k, n in sim.health.counts().items() if n} == expected
    texts = statustexts(peer)
    rejected = [t for t in texts if t.startswith("Input rejected")]
    assert len(rejected) == 1 and "1 BAD_CRC" in rejected[0] and "7 SP_REJECT" in rejected[0]
    assert "MAVLINK1" not in rejected[0]  # counted, but MAVLink 1 is accepted
    assert any(t.startswith("Param refused: ") and "SIM_MASS" in t for t in said)  # and why
    assert any(t.startswith("Setpoint rejected: thrust") for t in said)
    net.run(1.0)
    st = peer.take("SYS_STATUS")[-1]
    assert st.errors_count1 == 3 and st.errors_count2 == 11 and st.errors_count3 == 0 and st.errors_count4 == 3
    assert st.errors_comm == 17
    assert sim.vehicles[0].config.plant.mass_kg == mass  # the refused value stayed
    assert sim.fleet.status(0) == rec.STATUS_OK  # (and in Hold: only garbage for 2 s is setpoint loss)


def test_reports_are_rate_limited_and_quiet_when_clean():
    _sim, net, peer = hover_net()
    for _ in range(50):  # a second of flood: 50 batches
        hostile(peer)
        net.run(0.02)
    net.run(1.0)
    texts = [t for t in statustexts(peer) if t.startswith("Input rejected")]
    assert len(texts) == 1 and "50 BAD_CRC" in texts[0]  # 50 batches within t < 1 s: one text
    peer.take()
    net.run(2.0)  # nothing new: no text, counters still reported
    assert not [t for t in statustexts(peer) if t.startswith("Input rejected")]
    assert named_values(peer)["BAD_CRC"] == 50


def test_slightly_non_unit_quaternion_is_normalised_far_one_refused():
    sim, _net, peer = hover_net()
    offboard(sim, peer)
    roll = math.radians(10)
    q = [c * 1.05 for c in (math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0)]
    peer.send(attitude(0.5, q))
    assert sim.vehicles[0].row[rec.C_PHI] == np.float64(sim.vehicles[0].setpoint.attitude[0])
    assert abs(sim.vehicles[0].row[rec.C_PHI] - roll) < 1e-6
    before = sim.vehicles[0].setpoints_rejected
    peer.send(attitude(0.5, [2 * c for c in q]))
    peer.send(attitude(0.5, (0.0, 0.0, 0.0, 0.0)))
    assert sim.vehicles[0].setpoints_rejected == before + 2
    assert abs(sim.vehicles[0].row[rec.C_PHI] - roll) < 1e-6  # the last valid one stays


valid_thrust = st.floats(0.0, 1.0, width=32)
garbage = st.one_of(
    st.binary(max_size=80),
    st.builds(lambda t: attitude(t).pack(M.MAVLink(None, 255, 190))[:-2],
              st.floats(0, 1, width=32)),  # truncated
    st.builds(lambda t: attitude(t).pack(M.MAVLink(None, 255, 190)), st.sampled_from([math.nan, -1.0, 2.0, math.inf])),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(plan=st.lists(st.tuples(valid_thrust, st.lists(garbage, max_size=4)), min_size=1, max_size=12))
def test_valid_setpoints_among_garbage_are_all_applied(plan):
    sim, net, peer = hover_net()
    sim.fleet.set_param(0, "ATT_THR_MODE", 0)
    offboard(sim, peer)
    v = sim.vehicles[0]
    accepted = v.setpoints_accepted
    tmax = v.config.plant.thrust_max_n
    for thrust, junk in plan:
        peer.send(attitude(thrust))
        for g in junk:
            peer.send_bytes(g)
        sent = float(np.float32(thrust))
        assert v.row[rec.C_THRUST] == sent * tmax  # in the row before the next physics step
        net.run(0.01)
        assert v.mode.name == "OFFBOARD"
    assert v.setpoints_accepted == accepted + len(plan)
    assert sim.counters.handler_errors == 0 and sim.fleet.status(0) == rec.STATUS_OK


FUZZ = Target()


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.sampled_from(seeds()), ops=st.lists(st.tuples(st.integers(0, 400), st.integers(0, 255),
                                                          st.integers(0, 2)), max_size=6),
       repeat=st.integers(1, 3))
def test_receive_path_fuzz_mutated_frames(seed, ops, repeat):
    """Bounded fuzz of the receive path (bin/fuzz runs the same for longer): mutated real frames
    (byte changes, cuts, insertions), alone or repeated; the target checks its invariants."""
    FUZZ(mutate(seed, ops) * repeat)


def test_kind_names_fit_named_value_int():
    assert all(len(name) <= 10 for name in KINDS)


def test_drop_rate_is_the_refused_share_of_the_last_second():
    _sim, net, peer = hover_net()
    for _ in range(10):
        peer.send_bytes(b"\x01\x02\x03")  # refused
        peer.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))  # fine
    net.run(1.5)  # the report at t = 1 s covers (0, 1]
    peer.take()
    net.run(1.0)  # SYS_STATUS at t = 2 s carries it
    assert [m.drop_rate_comm for m in peer.take("SYS_STATUS")] == [5000]
    net.run(1.0)  # nothing refused in (1, 2]
    assert [m.drop_rate_comm for m in peer.take("SYS_STATUS")] == [0]
