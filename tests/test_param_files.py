"""Parameter files (QGroundControl .params, MAVProxy .parm), the parameter storage behind --eeprom,
MAV_CMD_PREFLIGHT_STORAGE, and the `quadsitl sim` options that use them."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from quadsitl.core.params import NAMES, ConfigError, paper
from quadsitl.autopilot import param_files as pf
from quadsitl.runtime.testing import SimProcess, free_udp_ports
from test_sitl_core import cmd, make, set_param

STORAGE = M.MAV_CMD_PREFLIGHT_STORAGE
REBOOT = M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN

QGC_PX4 = """# Onboard parameters for Vehicle 1
#
# Vehicle-Id Component-Id Name Value Type
1\t1\tMPC_XY_CRUISE\t7.5\t9
1\t1\tMIS_TAKEOFF_ALT\t4\t9
1\t1\tATT_THR_MODE\t1\t6
"""
PARM_ARDUPILOT = """# MAVProxy param save
WPNAV_SPEED      750
RTL_ALT,2000
GUID_OPTIONS 8   # collective thrust
"""


# --- reading ---------------------------------------------------------------------------------------
def test_qgc_params_file_is_read_in_px4_names():
    values = pf.parse(QGC_PX4, "f.params", "px4")
    assert values == {"MPC_XY_CRUISE": 7.5, "MIS_TAKEOFF_ALT": 4.0, "ATT_THR_MODE": 1}


def test_mavproxy_parm_file_is_read_in_arducopter_names_and_units():
    values = pf.parse(PARM_ARDUPILOT, "f.parm", "ardupilot")
    assert values == {"MPC_XY_CRUISE": 7.5, "RTL_RETURN_ALT": 20.0, "ATT_THR_MODE": 0}


def test_every_bad_line_is_named_and_nothing_is_applied(tmp_path):
    text = ("WPNAV_SPEED 500\n"
            "WPNAV_SPEDE 500\n"          # unknown, near a known name
            "COM_OF_LOSS_T 2\n"          # px4's name on an ardupilot vehicle
            "RTL_ALT fifteen\n"          # not a number
            "LAND_SPEED 5\n"             # out of ArduCopter's range
            "1\t2\tRTL_ALT\t1500\t6\n"   # another component
            "just-one-token\n")
    with pytest.raises(ConfigError) as exc:
        pf.parse(text, "bad.parm", "ardupilot")
    lines = str(exc.value).splitlines()
    assert [line.split(":")[1] for line in lines] == ["2", "3", "4", "5", "6", "7"]
    assert "unknown parameter WPNAV_SPEDE (did you mean WPNAV_SPEED?)" in lines[0]
    assert "COM_OF_LOSS_T is not a parameter of ardupilot; ardupilot calls it GUID_TIMEOUT" in lines[1]
    assert "'fifteen' is not a number" in lines[2]
    assert "LAND_SPEED: 5 is out of range (must be ≥ 30 and ≤ 200 cm/s)" in lines[3]
    assert "component 2" in lines[4] and "expected NAME VALUE" in lines[5]


def test_a_missing_file_is_one_error(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        pf.read(tmp_path / "nope.parm", "px4")


# --- writing -------------------------------------------------------------------------------------
@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
@pytest.mark.parametrize("suffix", [".params", ".parm"])
def test_a_saved_file_reads_back_as_the_same_parameters(tmp_path, personality, suffix):
    config = paper().for_personality(personality).replace_param("MPC_XY_CRUISE", 6.5) \
        .replace_param("SIM_KQ", 1.3e-7).replace_param("MPC_LAND_SPEED", 0.9)
    path = tmp_path / f"saved{suffix}"
    pf.save(path, config, personality, sysid=3)
    text = path.read_text()
    if suffix == ".params":
        assert "3\t1\tSIM_KQ\t1.3e-07\t9" in text
    else:
        assert text.splitlines()[1].split() == [next(iter(NAMES[personality])), "1.25"]
    assert len([line for line in text.splitlines() if not line.startswith("#")]) == len(NAMES[personality])
    back = pf.apply(paper().for_personality(personality), pf.read(path, personality))
    for name in NAMES[personality].values():
        assert name.get(back) == pytest.approx(name.get(config), rel=1e-12), name.name


def test_writes_replace_the_file_whole(tmp_path):
    path = tmp_path / "p.parm"
    pf.write(path, "A 1\n")
    pf.write(path, "B 2\n")
    assert path.read_text() == "B 2\n" and sorted(p.name for p in tmp_path.iterdir()) == ["p.parm"]


# --- storage and PREFLIGHT_STORAGE ----------------------------------------------------------------
def test_parameters_set_over_mavlink_survive_a_restart_with_a_storage_file(tmp_path):
    eeprom = tmp_path / "eeprom.parm"
    sim, net, c = make("px4", storage=pf.ParamStorage("px4", eeprom))
    assert eeprom.read_text().startswith("#")  # created at once
    set_param(c, "MPC_XY_CRUISE", 8.0)
    set_param(c, "ATT_ROLL_P", 0.35)
    assert [line.split() for line in eeprom.read_text().splitlines()[1:]] == [["ATT_ROLL_P", "0.35"],
                                                                            ["MPC_XY_CRUISE", "8"]]
    sim2, net2, c2 = make("px4", storage=pf.ParamStorage("px4", eeprom))
    assert (sim2.vehicles[0].config.outer.xy_cruise, sim2.vehicles[0].config.gains.roll_p) == (8.0, 0.35)
    sim3, _, _ = make("px4")
    assert sim3.vehicles[0].config.outer.xy_cruise == 5.0  # no storage file: the defaults


def test_px4_preflight_storage_reset_load_and_save(tmp_path):
    eeprom = tmp_path / "eeprom.params"
    sim, net, c = make("px4", storage=pf.ParamStorage("px4", eeprom))
    v = sim.vehicles[0]
    set_param(c, "ATT_ROLL_P", 0.4)
    c.take()
    assert cmd(c, STORAGE, 2) == M.MAV_RESULT_ACCEPTED  # reset to defaults, stored so
    assert v.config.gains.roll_p == 0.2
    assert [(p.param_id, round(p.param_value, 3)) for p in c.take("PARAM_VALUE")] == [("ATT_ROLL_P", 0.2)]
    assert "ATT_ROLL_P" not in eeprom.read_text()
    eeprom.write_text("1\t1\tMPC_XY_CRUISE\t9\t9\n")  # the storage changed under it
    assert cmd(c, STORAGE, 0) == M.MAV_RESULT_ACCEPTED and v.config.outer.xy_cruise == 9.0
    v.fleet.set_param(0, "MPC_XY_CRUISE", 6.0)  # in force, not yet stored
    assert cmd(c, STORAGE, 1) == M.MAV_RESULT_ACCEPTED and "MPC_XY_CRUISE\t6\t9" in eeprom.read_text()
    eeprom.write_text("NOPE 1\n")
    assert cmd(c, STORAGE, 0) == M.MAV_RESULT_FAILED and v.config.outer.xy_cruise == 6.0
    assert cmd(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert cmd(c, STORAGE, 1) == M.MAV_RESULT_TEMPORARILY_REJECTED  # not while armed
    assert cmd(c, STORAGE, 7) == M.MAV_RESULT_TEMPORARILY_REJECTED


def test_ardupilot_preflight_storage_erases_and_the_reboot_brings_the_defaults():
    sim, net, c = make("ardupilot")
    set_param(c, "WPNAV_SPEED", 500.0)
    assert cmd(c, REBOOT, 1) == 0
    assert sim.vehicles[0].config.outer.xy_cruise == 5.0  # stored: kept across the reboot
    assert cmd(c, STORAGE, 1) == M.MAV_RESULT_FAILED  # ArduPilot only erases
    c.take()
    assert cmd(c, STORAGE, 2) == M.MAV_RESULT_ACCEPTED
    assert "All parameters reset, reboot board" in [m.text for m in c.take("STATUSTEXT")]
    assert sim.vehicles[0].config.outer.xy_cruise == 5.0  # in force until the reboot
    assert cmd(c, REBOOT, 1) == 0
    assert sim.vehicles[0].config.outer.xy_cruise == 10.0


def test_storage_is_per_vehicle_without_a_file():
    sim, net, c = make("px4", count=2)
    c.send(M.MAVLink_param_set_message(2, 1, b"ATT_ROLL_P", 0.5, M.MAV_PARAM_TYPE_REAL32))
    for sysid in (1, 2):
        c.send(M.MAVLink_command_long_message(sysid, 1, REBOOT, 0, 1, 0, 0, 0, 0, 0, 0))
    assert [v.config.gains.roll_p for v in sim.vehicles] == [0.2, 0.5]


# --- the command line ------------------------------------------------------------------------------
def sim_cli(*args, timeout=30):
    return subprocess.run([sys.executable, "-m", "quadsitl", "sim", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_a_bad_params_file_stops_the_simulator_before_it_starts(tmp_path):
    bad = tmp_path / "bad.parm"
    bad.write_text("MPC_XY_CRUISE 7\nWPNAV_SPEED 500\nMIS_TAKEOFF_ALT -1\n")
    r = sim_cli("--params", str(bad), "--quiet")
    assert r.returncode == 2
    assert f"{bad}:2: WPNAV_SPEED is not a parameter of px4; px4 calls it MPC_XY_CRUISE" in r.stderr
    assert f"{bad}:3: MIS_TAKEOFF_ALT: -1.0 is out of range" in r.stderr
    r = sim_cli("--eeprom", str(tmp_path / "no-such-dir" / "e.parm"), "--quiet")
    assert r.returncode == 2 and "--eeprom" in r.stderr
    r = sim_cli("--eeprom", str(tmp_path / "e.parm"), "--count", "2", "--quiet")
    assert r.returncode == 2 and "--count 1" in r.stderr


@pytest.mark.network
def test_params_save_params_and_eeprom_from_the_command_line(tmp_path):
    """--params loads a file, --eeprom keeps what is set over MAVLink across a restart, and
    --save-params writes what is in force at the end."""
    given, eeprom, saved = tmp_path / "given.parm", tmp_path / "eeprom.parm", tmp_path / "saved.params"
    given.write_text("WPNAV_SPEED 300\n")
    args = ["--personality", "ardupilot", "--params", str(given), "--eeprom", str(eeprom),
            "--save-params", str(saved), "--speed", "4"]

    def session(set_rtl_alt: bool) -> dict[str, float]:
        (port,) = free_udp_ports(1)
        with SimProcess(*args, "--mavlink", f"udpin:127.0.0.1:{port}") as sim:
            sim.wait_banner()
            m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
            values: dict[str, float] = {}
            deadline = time.monotonic() + 10
            wanted = {"WPNAV_SPEED", "RTL_ALT"}
            while time.monotonic() < deadline and not wanted <= values.keys():
                m.mav.heartbeat_send(6, 8, 0, 0, 0)
                if set_rtl_alt and "RTL_ALT" not in values:
                    m.param_set_send("RTL_ALT", 3000, M.MAV_PARAM_TYPE_INT32)
                for name in wanted:
                    m.mav.param_request_read_send(1, 1, name.encode(), -1)
                pv = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
                if pv is not None and pv.param_id in wanted and (not set_rtl_alt or pv.param_id != "RTL_ALT"
                                                                 or pv.param_value == 3000):
                    values[pv.param_id] = pv.param_value
            m.close()
            sim.stop()
        return values

    assert session(set_rtl_alt=True) == {"WPNAV_SPEED": 300.0, "RTL_ALT": 3000.0}
    assert "RTL_ALT          3000" in eeprom.read_text() and "WPNAV_SPEED" not in eeprom.read_text()
    assert session(set_rtl_alt=False) == {"WPNAV_SPEED": 300.0, "RTL_ALT": 3000.0}  # from the eeprom
    assert "1\t1\tRTL_ALT\t3000\t6" in saved.read_text() and "1\t1\tWPNAV_SPEED\t300\t9" in saved.read_text()
    assert math.isfinite(pf.read(saved, "ardupilot")["RTL_RETURN_ALT"])
