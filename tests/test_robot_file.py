"""The robot file (companion/robot_file.py): the shipped examples load; each kind of mistake
is refused with the key at fault named."""

from __future__ import annotations

import math
import os
import socket
from pathlib import Path

import pytest

from companion import robot_file as rf

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper_robot.toml"
EMULATED = ROOT / "examples" / "paper_robot_emulated.toml"


def variant(tmp_path: Path, old: str, new: str, src: Path = PAPER) -> Path:
    """The paper robot's file with one piece of text replaced (it must be there)."""
    text = src.read_text()
    assert old in text, old
    out = tmp_path / "robot.toml"
    out.write_text(text.replace(old, new, 1))
    return out


def refused(path: Path, key: str, *words: str) -> rf.RobotFileError:
    with pytest.raises(rf.RobotFileError) as ei:
        rf.load(path)
    e = ei.value
    assert e.key == key, str(e)
    assert str(e).startswith(f"{path}: {key}: ")
    for w in words:
        assert w in e.reason, str(e)
    return e


@pytest.mark.parametrize("path", [PAPER, EMULATED])
def test_the_examples_load_into_params_and_a_device_table(path):
    r = rf.load(path)
    assert set(r.devices) == {"uwb", "imu", "gauge", "tracks", "fan"}
    assert r.params.estimator == "ekf" and r.params.m == 2.73 and r.params.fs_dev_action == "hold"
    assert r.start == (1.0, 1.0, pytest.approx(math.pi / 2)) and r.startup_timeout_s == 10.0
    assert r.by_role("encoders").name == "tracks"  # the ODrives give the encoders too
    can = r.buses["can"]
    assert can.kind == "can" and r.devices["fan"].bus == r.devices["tracks"].bus == "can"
    assert r.devices["fan"].options == {"controller_id": 10}
    assert r.devices["fan"].calibration == {"pole_pairs": 7, "sign": 1, "esc_timeout_s": 0.0}
    assert r.devices["gauge"].options == {"chamber_address": 0x76, "ambient_address": 0x77}
    assert r.devices["uwb"].options == {"baud": 921600}


def test_the_emulated_robot_differs_from_the_real_one_only_in_ports_and_the_tags_latency():
    a, b = rf.load(PAPER), rf.load(EMULATED)
    assert a.params == b.params
    for name, d in a.devices.items():
        e = b.devices[name]
        assert (d.driver, d.options, d.bus) == (e.driver, e.options, e.bus)
        if name != "uwb":
            assert d.calibration == e.calibration
    assert b.devices["uwb"].port.startswith("/tmp/wallclimb-emu/") and a.devices["uwb"].port == "/dev/ttyUSB0"
    assert b.devices["uwb"].calibration["latency_s"] == 0.05


def test_a_missing_device_is_named_with_the_driver_that_would_give_it(tmp_path):
    text = PAPER.read_text()
    cut = text[text.index("[devices.imu]"):text.index("[devices.gauge]")]
    p = tmp_path / "robot.toml"
    p.write_text(text.replace(cut, ""))
    refused(p, "devices", "imu", "heading", "witmotion")


def test_an_unknown_driver_is_refused_listing_the_known_ones(tmp_path):
    refused(variant(tmp_path, 'driver = "witmotion"', 'driver = "mpu6050"'), "devices.imu.driver",
            "'mpu6050'", "nlink", "witmotion")


def test_values_out_of_range_name_their_key_and_the_registrys_range(tmp_path):
    e = refused(variant(tmp_path, "m = 2.73", "m = 273.0"), "params.robot.m", "273.0 kg", "[0.1, 100.0]")
    assert "above its physical range" in e.reason
    refused(variant(tmp_path, "fan_max_rpm = 30000.0", "fan_max_rpm = -5"), "params.fan.fan_max_rpm", "below")
    refused(variant(tmp_path, "pole_pairs = 7", "pole_pairs = 0"), "devices.fan.calibration.pole_pairs", "[1, 50]")
    refused(variant(tmp_path, "left_node = 0", "left_node = 64"), "devices.tracks.left_node", "[0, 63]")
    refused(variant(tmp_path, "sign_right = -1", "sign_right = 0"), "devices.tracks.calibration.sign_right",
            "one of -1, 1")
    refused(variant(tmp_path, "baud = 921600", "baud = 1000"), "devices.uwb.baud")
    refused(variant(tmp_path, 'fs_dev_action = "hold"', 'fs_dev_action = "land"'),
            "params.failsafe.fs_dev_action", "hold, stop, none")
    refused(variant(tmp_path, "startup_timeout_s = 10.0", 'startup_timeout_s = "soon"'),
            "robot.startup_timeout_s", "not a number")


def test_unknown_keys_tunables_and_misplaced_parameters_are_refused(tmp_path):
    refused(variant(tmp_path, "m = 2.73", "mass = 2.73"), "params.robot.mass", "unknown parameter")
    refused(variant(tmp_path, "m = 2.73", "m = 2.73\nKx = 0.5"), "params.robot.Kx", "belongs to [params.control]")
    refused(variant(tmp_path, "ctrl_rate_hz = 100.0", "ctrl_rate_hz = 100.0\nKx = 0.5"), "params.control.Kx",
            "tunable over MAVLink (CTRL_KX)")
    refused(variant(tmp_path, "pole_pairs = 7", "pole_pairs = 7\npoles = 14"), "devices.fan.calibration.poles",
            "unknown key")
    refused(variant(tmp_path, "controller_id = 10", "controller_id = 10\nnode = 3"), "devices.fan.node", "unknown key")
    refused(variant(tmp_path, "[robot]", "[robots]"), "robots", "unknown table")
    refused(variant(tmp_path, "controller_id = 10\n", ""), "devices.fan.controller_id", "missing")


def test_a_device_on_a_bus_that_is_not_declared_or_of_the_wrong_kind(tmp_path):
    refused(variant(tmp_path, 'bus = "can"\ncontroller_id', 'bus = "can2"\ncontroller_id'), "devices.fan.bus",
            "kind 'can'", "defined: can")
    refused(variant(tmp_path, 'bus = "i2c"', 'bus = "can"'), "devices.gauge.bus", "kind 'i2c'")
    refused(variant(tmp_path, 'port = "/dev/ttyUSB1"', 'port = "ttyUSB1"'), "devices.imu.port", "absolute")
    refused(variant(tmp_path, 'spec = "slcan:/dev/ttyACM0@1000000"', 'spec = "slcan:/dev/ttyACM0@123"'),
            "buses.can.spec", "bitrate")
    refused(variant(tmp_path, 'kind = "can"', 'kind = "spi"'), "buses.can.kind", "can, i2c")


def test_an_i2c_spec_of_no_form_the_bus_takes_is_refused_as_the_file_loads(tmp_path):
    """companion/drivers/i2c_bus.py parse_spec, as open_i2c and check_ports read it."""
    from companion.drivers.i2c_bus import parse_spec
    for bad, why in (("i2c-1", "expected '/dev/i2c-N'"), ("unix:", "socket path"), ("/tmp/i2c", "expected")):
        refused(variant(tmp_path, 'spec = "/dev/i2c-1"', f'spec = "{bad}"'), "buses.i2c.spec", why)
        with pytest.raises(ValueError, match=why):
            parse_spec(bad)
    assert parse_spec("1") == parse_spec("/dev/i2c-1") == ("i2c-dev", "/dev/i2c-1")
    assert parse_spec("unix:/tmp/x.sock") == ("unix", "/tmp/x.sock")
    assert rf.load(variant(tmp_path, 'spec = "/dev/i2c-1"', 'spec = "1"')).buses["i2c"].spec == "1"


def test_two_devices_giving_the_same_role_are_refused(tmp_path):
    p = variant(tmp_path, "[devices.imu]", '[devices.uwb2]\ndriver = "nlink"\nport = "/dev/ttyUSB3"\n\n[devices.imu]')
    refused(p, "devices.uwb2", "second device", "devices.uwb")


def test_a_driver_or_bus_that_is_not_a_name_is_refused_with_its_key(tmp_path):
    refused(variant(tmp_path, 'driver = "nlink"', 'driver = ["nlink"]'), "devices.uwb.driver", "['nlink']")
    refused(variant(tmp_path, 'bus = "can"\ncontroller_id', 'bus = {a = 1}\ncontroller_id'), "devices.fan.bus",
            "kind 'can'")


def test_a_fan_that_cannot_hold_the_robot_is_refused_with_the_figures(tmp_path):
    """PARAM_SET's suction check (companion/mavlink/param_safety.py) on the robot file: at
    Table 2's robot and wall, Ks 2 x dp_min is 4335 Pa heading up (90 deg); 20000 rpm holds
    9e-6 x 20000^2 / 1.15 = 3130 Pa."""
    refused(variant(tmp_path, "fan_max_rpm = 30000.0", "fan_max_rpm = 20000.0"), "params.fan",
            "cannot hold", "4335 Pa at heading 90 deg", "= 3130 Pa", "fan_max_rpm", "20000")
    refused(variant(tmp_path, "fan_k_pa_per_rpm2 = 9.0e-6", "fan_k_pa_per_rpm2 = 4.0e-6"), "params.fan", "cannot hold")
    bench = variant(tmp_path, "[robot]", "[robot]\nbench = true")
    text = bench.read_text().replace("fan_max_rpm = 30000.0", "fan_max_rpm = 20000.0")
    bench.write_text(text)
    refused(bench, "params.fan", "cannot hold")  # on a bench too: the file describes a robot that falls


def test_on_a_wall_the_suction_failsafe_must_bring_full_suction_and_the_vesc_hold_the_fan(tmp_path):
    for action in ("none", "hold"):
        refused(variant(tmp_path, 'fs_dp_action = "stop"', f'fs_dp_action = "{action}"'),
                "params.failsafe.fs_dp_action", f"'{action}' on a wall", "bench = true")
    e = refused(variant(tmp_path, "esc_timeout_s = 0.0 ", "esc_timeout_s = 1.0 "),
                "devices.fan.calibration.esc_timeout_s", "1 s on a wall", "releases the fan", "bench = true")
    assert "App Timeout to 0" in e.reason
    refused(variant(tmp_path, "esc_timeout_s = 0.0 ", "# "), "devices.fan.calibration.esc_timeout_s",
            "1 s on a wall")  # not declared: the VESC's factory default, 1000 ms
    text = PAPER.read_text().replace("[robot]", "[robot]\nbench = true", 1)
    text = text.replace('fs_dp_action = "stop"', 'fs_dp_action = "none"').replace("esc_timeout_s = 0.0 ", "esc_timeout_s = 1.0 ")
    (tmp_path / "bench.toml").write_text(text)
    r = rf.load(tmp_path / "bench.toml")  # on a bench, with the fan exposed: allowed
    assert r.bench and r.params.fs_dp_action == "none" and r.devices["fan"].calibration["esc_timeout_s"] == 1.0
    assert not rf.load(PAPER).bench
    refused(variant(tmp_path, "[robot]", '[robot]\nbench = "yes"'), "robot.bench", "not true or false")


def test_the_wall_checks_run_again_on_the_parameters_in_effect():
    """--set comes after the robot file (companion/cli.py): open_robot checks what is in effect."""
    from companion import robot_devices as rd
    robot = rf.load(PAPER)
    with pytest.raises(rf.RobotFileError, match="fs_dp_action: 'none' on a wall"):
        rd.open_robot(robot, robot.params.replace(fs_dp_action="none"))
    with pytest.raises(rf.RobotFileError, match="params.fan: the fan cannot hold"):
        rd.open_robot(robot, robot.params.replace(fan_max_rpm=15000.0))


def test_a_toml_syntax_error_or_a_missing_file_names_the_file(tmp_path):
    refused(variant(tmp_path, "m = 2.73", "m = = 2.73"), "(file)", "not valid TOML")
    with pytest.raises(rf.RobotFileError, match="No such file"):
        rf.load(tmp_path / "nope.toml")


# --- ports -----------------------------------------------------------------------------------
def _ports(tmp_path: Path, uwb: str, imu: str, can: str, i2c: str) -> rf.RobotFile:
    text = EMULATED.read_text()
    for old, new in (("/tmp/wallclimb-emu/uwb", uwb), ("/tmp/wallclimb-emu/imu", imu),
                     ("/tmp/wallclimb-emu/can", can), ("/tmp/wallclimb-emu/i2c.sock", i2c)):
        text = text.replace(old, new)
    p = tmp_path / "robot.toml"
    p.write_text(text)
    return rf.load(p)


@pytest.fixture
def ports(tmp_path):
    """Two ptys (UWB, IMU), one more for the SLCAN adapter, a Unix socket for I2C."""
    fds = [os.openpty() for _ in range(3)]
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.bind(str(tmp_path / "i2c.sock"))
    yield [os.ttyname(s) for _, s in fds] + [str(tmp_path / "i2c.sock")]
    sock.close()
    for m, s in fds:
        os.close(m)
        os.close(s)


def test_ports_that_exist_and_are_ttys_pass(tmp_path, ports):
    rf.check_ports(_ports(tmp_path, *ports))


def test_a_port_that_does_not_exist_or_is_not_a_tty_is_named(tmp_path, ports):
    uwb, imu, can, i2c = ports
    with pytest.raises(rf.RobotFileError) as ei:
        rf.check_ports(_ports(tmp_path, uwb, str(tmp_path / "ttyUSB9"), can, i2c))
    assert ei.value.key == "devices.imu.port" and "does not exist" in ei.value.reason
    with pytest.raises(rf.RobotFileError) as ei:
        rf.check_ports(_ports(tmp_path, "/dev/null", imu, can, i2c))  # a character device, not a tty
    assert ei.value.key == "devices.uwb.port" and "not a tty" in ei.value.reason
    plain = tmp_path / "plain"
    plain.write_text("")
    with pytest.raises(rf.RobotFileError) as ei:
        rf.check_ports(_ports(tmp_path, uwb, imu, str(plain), i2c))
    assert ei.value.key == "buses.can.spec" and "not a character device" in ei.value.reason
    with pytest.raises(rf.RobotFileError) as ei:
        rf.check_ports(_ports(tmp_path, uwb, imu, can, str(plain)))
    assert ei.value.key == "buses.i2c.spec" and "not a Unix socket" in ei.value.reason
    text = (tmp_path / "robot.toml").read_text().replace(f'"unix:{plain}"', '"9999"')  # a bus number
    (tmp_path / "robot.toml").write_text(text)
    with pytest.raises(rf.RobotFileError) as ei:
        rf.check_ports(rf.load(tmp_path / "robot.toml"))
    assert ei.value.key == "buses.i2c.spec" and ei.value.reason.startswith("/dev/i2c-9999 does not exist")
