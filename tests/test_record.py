"""The vehicle record is declared once: its columns, the parameters that land in it, and state that
only some airframes need (the motor-delay buffer) allocated only for them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadsitl.core import record as rec
from quadsitl.core.fleet import Fleet, write_params
from quadsitl.core.params import PARAMS, STATE_PARAMS, Config, paper, realistic


@pytest.mark.logic
def test_every_column_has_one_index_and_the_sections_tile_the_row():
    indices = sorted(rec.LAYOUT.index.values())
    assert indices == list(range(rec.WIDTH))
    spans = sorted((s.start, s.stop) for s in rec.LAYOUT.sections.values())
    assert spans[0][0] == 0 and spans[-1][1] == rec.WIDTH
    assert all(a[1] == b[0] for a, b in zip(spans, spans[1:]))
    # the module constants are the declaration's
    assert rec.PHI == rec.LAYOUT.index["PHI"] and rec.C_ZDOT == rec.LAYOUT.index["C_ZDOT"]
    assert rec.STATE == slice(0, 12) and rec.STATE_NAMES[6] == "phi"


@pytest.mark.logic
def test_layout_refuses_a_column_declared_twice():
    with pytest.raises(ValueError, match="declared twice"):
        rec.Layout((("A", ("X", "Y")), ("B", ("X",))))


@pytest.mark.logic
def test_each_physics_parameter_lands_in_its_declared_column_converted():
    """Give every parameter the physics reads a distinct value and find each where its declaration
    says, converted as it says (degrees to radians, seconds to whole ticks)."""
    config = Config()
    dt = 0.01
    for k, spec in enumerate(STATE_PARAMS):
        if spec.kind is int:
            value = int(spec.hi)
        elif spec.name == "SIM_MOT_DELAY":
            value = 0.03  # 3 ticks, within the buffer
        else:  # a distinct value inside the range
            lo = spec.lo if math.isfinite(spec.lo) else 0.0
            hi = spec.hi if math.isfinite(spec.hi) else lo + 100.0
            value = lo + (hi - lo) * (k + 1) / (len(STATE_PARAMS) + 2)
        config = config.replace_param(spec.name, value)
    row = np.zeros(rec.WIDTH)
    write_params(row, config, dt)
    for spec in STATE_PARAMS:
        got = row[rec.LAYOUT.index[spec.state]]
        assert got == spec.state_value(config.get_param(spec.name), dt), spec.name
    assert row[rec.K_TILT_GUARD] == pytest.approx(math.radians(config.plant.tilt_guard_deg))
    assert row[rec.K_DELAY_STEPS] == 3
    # and nothing outside the parameter section was written
    assert not row[: rec.PARAMS.start].any() and not row[rec.PARAMS.stop :].any()


@pytest.mark.logic
def test_parameters_without_a_column_are_not_in_the_row():
    names = {s.name for s in STATE_PARAMS}
    assert "COM_OF_LOSS_T" in PARAMS and "COM_OF_LOSS_T" not in names
    assert len(rec.LAYOUT.names("PARAMS")) == len(STATE_PARAMS)


@pytest.mark.logic
def test_the_paper_vehicle_has_no_auxiliary_record_and_stays_under_1_kb():
    """The paper's vehicle carries neither the motor-delay buffer nor the quaternion body's
    attitude; the realistic one (a delay, the quaternion body) carries both."""
    fleet = Fleet(paper(), n=3)
    assert fleet.aux.shape == (3, 0)
    assert fleet.ws.shape[1] * 8 + fleet.aux.shape[1] * 8 <= 1024
    assert Fleet(realistic(), n=3).aux.shape == (3, rec.AUX_WIDTH)
    for name in ("SIM_MOT_DELAY", "SIM_BODY"):  # each alone puts a vehicle on one
        value = 0.02 if name == "SIM_MOT_DELAY" else 1
        assert Fleet(paper().replace_param(name, value), n=2).aux.shape == (2, rec.AUX_WIDTH)


def test_switching_a_delay_on_in_flight_gives_a_primed_buffer():
    """SIM_MOT_DELAY set live on a hovering paper vehicle: the buffer appears, filled with the
    rotor speeds it has, so the hover goes on (the motors do not drop for the delay's length)."""
    cfg = paper().replace_param("SIM_OMEGA_LIM", 1)
    fleet = Fleet(cfg, n=1)
    fleet.reset(0, [0, 0, -10] + [0] * 9, armed=True)
    fleet.ws[0, rec.C_MODE] = 0  # attitude and ż references: hold level, ż = 0
    fleet.step(50)
    fleet.set_param(0, "SIM_MOT_DELAY", 0.05)
    assert fleet.aux.shape == (1, rec.AUX_WIDTH)
    fleet.step(100)
    assert abs(fleet.ws[0, rec.VZ]) < 0.05 and abs(fleet.ws[0, rec.Z] + 10) < 0.05
