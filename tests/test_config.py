"""Bad configuration is refused with a message that names the key."""

import math

import pytest

from quadsitl.core.fleet import Fleet
from quadsitl.core.params import PARAMS, ConfigError, airframe, load_config, paper
from quadsitl.scenario import definition


def write(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_defaults_are_tables_2_and_3():
    c = paper()
    assert (c.plant.mass_kg, c.plant.arm_length_m, c.plant.ixx_kgm2, c.plant.izz_kgm2) == (
        1.25, 0.265, 0.0232, 0.0468)
    g = c.gains
    assert (g.roll_p, g.roll_i, g.roll_d, g.yaw_p, g.yaw_d, g.zvel_p, g.zvel_i) == (
        0.2, 0.0, 0.15, 0.8, 0.3, 10.0, 0.2)
    assert PARAMS["SIM_MASS"].uncertainty == ("relative", 0.10)
    assert PARAMS["SIM_IXX"].uncertainty == ("absolute", 0.01)
    assert c.plant.ideal_actuators and not airframe("realistic").plant.ideal_actuators
    assert 0.45 < c.plant.mass_kg * 9.81 / c.plant.thrust_max_n < 0.55  # hover ≈ 0.5


def test_example_file_loads(tmp_path):
    from importlib.resources import files

    cfg = load_config(files("quadsitl") / "presets" / "example.toml")
    assert cfg == paper()


@pytest.mark.parametrize("text,key", [
    ("[params]\nSIM_MAS = 1.0\n", "params.SIM_MAS"),
    ("[params]\nSIM_MASS = -1.0\n", "params.SIM_MASS"),
    ("[params]\nsim_ixx = 0\n", "params.sim_ixx"),
    ("[params]\nATT_ROLL_P = nan\n", "params.ATT_ROLL_P"),
    ("[params]\nATT_ROLL_P = \"fast\"\n", "params.ATT_ROLL_P"),
    ("colour = 3\n", "colour"),
    ("airframe = \"hexa\"\n", "airframe"),
])
def test_bad_airframe_file_names_the_key(tmp_path, text, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(write(tmp_path, text))


def test_unknown_key_suggests_the_close_name(tmp_path):
    with pytest.raises(ConfigError, match="did you mean SIM_MASS"):
        load_config(write(tmp_path, "[params]\nSIM_MAS = 1.0\n"))


@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan])
def test_non_positive_dt_is_refused(dt):
    with pytest.raises(ConfigError, match="dt"):
        Fleet(paper(), dt=dt)


@pytest.mark.parametrize("text,key", [
    ("dt = 0\n", "dt"),
    ("dt = -1\n", "dt"),
    ("integrator = \"rk45\"\n", "integrator"),
    ("[initial]\nposition = [0, 0]\n", "initial.position"),
    ("[initial]\nspin = 1\n", "initial.spin"),
    ("[[setpoint]]\nroll_deg = 5\n", r"setpoint\[0\]\.t"),
    ("[[setpoint]]\nt = 0\nroll = 5\n", r"setpoint\[0\]\.roll"),
    ("duration = 1\n[[setpoint]]\nt = 3\n", r"setpoint\[0\]\.t"),
    ("[[setpoint]]\nt = 1\n[[setpoint]]\nt = 0.5\n", r"setpoint\[1\]\.t"),
    ("[params]\nSIM_IZZ = -0.1\n", "params.SIM_IZZ"),
])
def test_bad_scenario_file_names_the_key(tmp_path, text, key):
    with pytest.raises(ConfigError, match=key):
        definition.load(write(tmp_path, text))


def test_replace_param_validates_and_keeps_the_old_value():
    c = paper()
    with pytest.raises(ConfigError, match="SIM_MASS"):
        c.replace_param("SIM_MASS", 0.0)
    assert c.replace_param("sim_mass", 1.5).plant.mass_kg == 1.5
    assert c.plant.mass_kg == 1.25  # frozen: the original is unchanged


@pytest.mark.parametrize("value", [math.inf, -math.inf, 0.5])
def test_integer_parameters_refuse_non_integers(value):
    with pytest.raises(ConfigError, match="ATT_THR_MODE"):
        paper().replace_param("ATT_THR_MODE", value)
