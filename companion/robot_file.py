"""The robot file: one TOML file that says what the robot is and what it is wired to.

    companion --robot examples/paper_robot.toml

It names each device (its driver, its serial port or the bus it is on, its calibration) and
holds the robot's physical description: the parameters a ground station may not change
(``config_only`` in the registry, common/params.py: mass, geometry, fan and motor limits,
failsafe actions, the control rate) and those that never go over the link (the sensors'
rates). Tuning a ground station may change belongs in ``--config`` or the parameter file.

    [robot]            name, the estimator's start pose (start_x_m, start_y_m, start_psi_deg),
                       startup_timeout_s (each device's first good reading within it),
                       bench = true for a robot that is not on a wall (below)
    [params.GROUP]     NAME = value: registry parameters, checked against their ranges and units
    [buses.NAME]       kind = "can" | "i2c", spec = "slcan:/dev/ttyACM0@1000000" | "/dev/i2c-1" ...
    [devices.NAME]     driver = a name in DRIVERS; port = "/dev/ttyUSB0" (serial) or bus = NAME;
                       the driver's options (baud, node ids, addresses)
    [devices.NAME.calibration]   the driver's calibration values

``load(path)`` checks everything that does not need the hardware and returns a RobotFile
(Params and the device table); ``check_ports(robot)``, as companion/robot_devices.py opens the
devices, that each port and bus exists and is what it must be (a tty, an I2C character
device, a socket). Every error is a RobotFileError naming the file and the key.
What would drop the robot off its wall is refused too (``check_wall``; ``bench = true`` in
[robot], a robot not on a wall, lifts all but the fan's capacity).
"""

from __future__ import annotations

import math
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

from common.params import Params, read_toml, spec
import companion.params  # noqa: F401  (the tables a robot file may name must be registered)
import estimator.params  # noqa: F401
import mission.params  # noqa: F401

#: what the companion needs, by role, and what each is for (errors say it)
ROLES = {"uwb": "absolute position on the wall", "imu": "heading, yaw rate, gravity",
         "gauge": "chamber pressure (suction)", "tracks": "the sprocket motor controllers",
         "fan": "the suction fan's controller", "encoders": "sprocket speeds"}
REQUIRED_ROLES = ("uwb", "imu", "gauge", "tracks", "fan")  # encoders: the estimator runs DEGRADED without
SERIAL_BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)


class RobotFileError(ValueError):
    """A robot file that cannot be used; ``key`` is the dotted key at fault."""

    def __init__(self, path: str | os.PathLike, key: str, reason: str) -> None:
        self.path, self.key, self.reason = os.fspath(path), key, reason
        super().__init__(f"{self.path}: {key}: {reason}")


@dataclass(frozen=True)
class Opt:
    """One option or calibration value a driver takes: unit, inclusive range, default
    (None: required), and ``kind`` int or float; ``choices`` restricts it further."""
    unit: str
    lo: float
    hi: float
    default: float | int | None = None
    kind: type = float
    choices: tuple = ()
    doc: str = ""


@dataclass(frozen=True)
class DriverSpec:
    """A driver the robot file may name. ``attach``: 'serial' (port = a tty), 'i2c' or 'can'
    (bus = a [buses] name of that kind)."""
    module: str  # where it lives (messages say so when it is missing)
    roles: tuple[str, ...]
    attach: str
    options: Mapping[str, Opt] = field(default_factory=dict)
    calibration: Mapping[str, Opt] = field(default_factory=dict)
    doc: str = ""


_NODE = Opt("-", 0, 63, kind=int, doc="CANSimple node id (axis.config.can.node_id)")
_SIGN = Opt("-", -1, 1, kind=int, choices=(-1, 1), doc="+1 or -1: a sprocket turning forward")
_I2C_ADDR = Opt("-", 0x03, 0x77, kind=int, doc="7-bit I2C address")

DRIVERS: dict[str, DriverSpec] = {
    "nlink": DriverSpec(
        "companion/drivers/nlink.py", ("uwb",), "serial",
        {"baud": Opt("baud", 9600, 921600, 921600, int, SERIAL_BAUDS)},
        {"origin_x_m": Opt("m", -1e4, 1e4, 0.0, doc="the anchors' origin on the wall (wall X)"),
         "origin_y_m": Opt("m", -1e4, 1e4, 0.0, doc="the anchors' origin on the wall (wall Y)"),
         "yaw_deg": Opt("deg", -180.0, 180.0, 0.0, doc="the anchors' x axis from the wall's X axis"),
         "latency_s": Opt("s", 0.0, 1.0, 0.001, doc="the tag's delay beyond the least-delayed frame")},
        "Nooploop LinkTrack tag, NLink_LinkTrack_Tag_Frame0"),
    "witmotion": DriverSpec(
        "companion/drivers/witmotion.py", ("imu",), "serial",
        {"baud": Opt("baud", 9600, 921600, 115200, int, SERIAL_BAUDS)},
        {"mount_yaw_deg": Opt("deg", -180.0, 180.0, 0.0, doc="the sensor's x axis from the body's forward axis"),
         "level_heading_offset_deg": Opt("deg", -180.0, 180.0, 0.0, doc="on a level wall: the magnetic yaw's offset"),
         "level_tilt_deg": Opt("deg", 0.0, 89.0, 10.0, doc="below this tilt the wall counts as level")},
        "WitMotion serial IMU (0x55 frames); the wall's inclination is params.wall.gamma_deg"),
    "bmp3xx": DriverSpec(
        "companion/drivers/baro_gauge.py, bmp3xx.py, i2c_bus.py", ("gauge",), "i2c",
        {"chamber_address": _I2C_ADDR, "ambient_address": _I2C_ADDR},
        {"offset_pa": Opt("Pa", -2000.0, 2000.0, 0.0, doc="chamber minus ambient reading at rest")},
        "two Bosch BMP3xx barometers (BMP388/390), one in the chamber and one outside: dp = ambient - chamber"),
    "odrive_can": DriverSpec(
        "companion/drivers/odrive_can.py", ("tracks", "encoders"), "can",
        {"left_node": _NODE, "right_node": _NODE},
        {"gear_ratio": Opt("-", 0.01, 1000.0, 20.0, doc="motor turns per sprocket turn"),
         "sign_left": Opt("-", -1, 1, 1, int, (-1, 1)), "sign_right": Opt("-", -1, 1, -1, int, (-1, 1))},
        "two ODrive axes over CANSimple: the tracks' speeds and their encoders"),
    "vesc_can": DriverSpec(
        "companion/drivers/vesc_can.py", ("fan",), "can",
        {"controller_id": Opt("-", 0, 253, kind=int, doc="VESC controller id (app CAN id)")},
        {"pole_pairs": Opt("-", 1, 50, 7, int, doc="the fan motor's pole pairs: eRPM = rpm x pole_pairs"),
         "sign": Opt("-", -1, 1, 1, int, (-1, 1), doc="-1 if positive eRPM turns this fan backwards"),
         "esc_timeout_s": Opt("s", 0.0, 60.0, 1.0, doc="the VESC's App 'Timeout' (0: disabled, the fan "
                              "holds its last set-point while the companion is down)")},
        "VESC over CAN: the fan's speed (CAN_PACKET_SET_RPM) and status"),
}
BUS_KINDS = ("can", "i2c")


@dataclass(frozen=True)
class Device:
    name: str
    driver: str
    roles: tuple[str, ...]
    port: str | None  # a serial device's tty
    bus: str | None  # a [buses] name
    options: dict[str, Any]
    calibration: dict[str, Any]


@dataclass(frozen=True)
class Bus:
    name: str
    kind: str  # 'can' | 'i2c'
    spec: str


@dataclass(frozen=True)
class RobotFile:
    path: Path
    name: str
    params: Params
    devices: dict[str, Device]
    buses: dict[str, Bus]
    start: tuple[float, float, float]  # x_m, y_m, psi_rad: the estimator's seed
    startup_timeout_s: float
    bench: bool = False  # not on a wall: the wall-only refusals are lifted (module docstring)

    def by_role(self, role: str) -> Device | None:
        return next((d for d in self.devices.values() if role in d.roles), None)


_ROBOT_KEYS = {"name": None, "start_x_m": Opt("m", -1e4, 1e4, 1.0), "start_y_m": Opt("m", -1e4, 1e4, 1.0),
               "start_psi_deg": Opt("deg", -360.0, 360.0, 90.0),
               "startup_timeout_s": Opt("s", 0.1, 600.0, 10.0)}


def _value(path, key: str, v: Any, o: Opt) -> float | int:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise RobotFileError(path, key, f"{v!r} is not a number ({o.unit})")
    if not math.isfinite(v):
        raise RobotFileError(path, key, f"{v!r} is not finite")
    if o.kind is int and v != int(v):
        raise RobotFileError(path, key, f"{v!r} is not an integer")
    if not o.lo <= v <= o.hi:
        raise RobotFileError(path, key, f"{v} {o.unit} is outside its range [{o.lo}, {o.hi}]")
    if o.choices and v not in o.choices:
        raise RobotFileError(path, key, f"{v!r} is not one of {', '.join(map(str, o.choices))}")
    return o.kind(v)


def _values(path, prefix: str, given: Mapping, opts: Mapping[str, Opt]) -> dict[str, Any]:
    """Check ``given`` against ``opts``: unknown keys and missing required ones refused."""
    for k in given:
        if k not in opts:
            raise RobotFileError(path, f"{prefix}.{k}", f"unknown key (known: {', '.join(opts) or 'none'})")
    out = {}
    for k, o in opts.items():
        if k in given:
            out[k] = _value(path, f"{prefix}.{k}", given[k], o)
        elif o.default is None:
            raise RobotFileError(path, f"{prefix}.{k}", f"missing ({o.doc or o.unit})")
        else:
            out[k] = o.default
    return out


def _table(path, key: str, v: Any) -> Mapping:
    if not isinstance(v, Mapping):
        raise RobotFileError(path, key, f"must be a table, not {type(v).__name__}")
    return v


def _params(path, data: Mapping, base: Params) -> Params:
    """[params.GROUP] tables: config_only parameters, or those never on the link."""
    flat: dict[str, Any] = {}
    for group, table in _table(path, "params", data).items():
        for name, v in _table(path, f"params.{group}", table).items():
            key = f"params.{group}.{name}"
            try:
                ps = spec(name)
            except ValueError as e:
                raise RobotFileError(path, key, str(e)) from None
            if ps.group != group:
                raise RobotFileError(path, key, f"parameter {name!r} belongs to [params.{ps.group}]")
            if ps.tunable and ps.mav_id:
                raise RobotFileError(path, key, f"tunable over MAVLink ({ps.mav_id}): tuning belongs in "
                                     "--config or the parameter file; the robot file holds what the robot is")
            try:
                flat[name] = ps.check(v)
            except ValueError as e:
                raise RobotFileError(path, key, str(e)) from None
    try:
        return base.replace(**flat)
    except ValueError as e:  # a check between parameters (common/params.py cross checks)
        raise RobotFileError(path, "params", str(e)) from None


def _parse_spec(kind: str, sp: str):
    """A bus's spec parsed by its driver module (ValueError when it is of no form it takes)."""
    from companion.drivers import can_bus, i2c_bus
    return (can_bus if kind == "can" else i2c_bus).parse_spec(sp)


def _buses(path, data: Mapping) -> dict[str, Bus]:
    out = {}
    for name, t in _table(path, "buses", data).items():
        t = _table(path, f"buses.{name}", t)
        for k in t:
            if k not in ("kind", "spec"):
                raise RobotFileError(path, f"buses.{name}.{k}", "unknown key (known: kind, spec)")
        kind, sp = t.get("kind"), t.get("spec")
        if kind not in BUS_KINDS:
            raise RobotFileError(path, f"buses.{name}.kind", f"{kind!r} is not one of {', '.join(BUS_KINDS)}")
        if not isinstance(sp, str) or not sp:
            raise RobotFileError(path, f"buses.{name}.spec", "missing (a string: 'slcan:/dev/ttyACM0@1000000', "
                                 "'socketcan:can0', '/dev/i2c-1', 'unix:/path')")
        try:
            _parse_spec(kind, sp)
        except ValueError as e:
            raise RobotFileError(path, f"buses.{name}.spec", str(e)) from None
        out[name] = Bus(name, kind, sp)
    return out


def _device(path, name: str, t: Mapping, buses: Mapping[str, Bus]) -> Device:
    key = f"devices.{name}"
    t = dict(_table(path, key, t))
    drv = t.pop("driver", None)
    if not isinstance(drv, str) or drv not in DRIVERS:  # a list or table is not a name (nor hashable)
        raise RobotFileError(path, f"{key}.driver", f"unknown driver {drv!r} (known: {', '.join(DRIVERS)})")
    d = DRIVERS[drv]
    port = bus = None
    if d.attach == "serial":
        port = t.pop("port", None)
        if not isinstance(port, str) or not port.startswith("/"):
            raise RobotFileError(path, f"{key}.port", f"driver {drv!r} needs port = an absolute tty path "
                                 "(e.g. /dev/ttyUSB0)")
    else:
        bus = t.pop("bus", None)
        if not isinstance(bus, str) or bus not in buses or buses[bus].kind != d.attach:
            have = [b.name for b in buses.values() if b.kind == d.attach]
            raise RobotFileError(path, f"{key}.bus", f"driver {drv!r} needs bus = a [buses] table of kind "
                                 f"{d.attach!r} (defined: {', '.join(have) or 'none'})")
    cal = _table(path, f"{key}.calibration", t.pop("calibration", {}))
    options = _values(path, key, t, d.options)
    calib = _values(path, f"{key}.calibration", cal, d.calibration)
    return Device(name, drv, d.roles, port, bus, options, calib)


def load(path: str | os.PathLike, base: Params | None = None) -> RobotFile:
    """The robot file at ``path``, checked (not its ports: check_ports). ``base``: the
    parameters it applies to (default the registry's defaults). estimator is forced to
    'ekf': a robot has no truth."""
    path = Path(path)
    try:
        data = read_toml(path)
    except OSError as e:
        raise RobotFileError(path, "(file)", e.strerror or str(e)) from None
    except ValueError as e:
        raise RobotFileError(path, "(file)", str(e).split(": ", 1)[-1]) from None
    for k in data:
        if k not in ("robot", "params", "buses", "devices"):
            raise RobotFileError(path, k, "unknown table (known: robot, params, buses, devices)")
    rob = dict(_table(path, "robot", data.get("robot", {})))
    name, bench = rob.pop("name", path.stem), rob.pop("bench", False)
    if not isinstance(name, str):
        raise RobotFileError(path, "robot.name", "must be a string")
    if not isinstance(bench, bool):
        raise RobotFileError(path, "robot.bench", f"{bench!r} is not true or false")
    r = _values(path, "robot", rob, {k: o for k, o in _ROBOT_KEYS.items() if o is not None})
    params = _params(path, data.get("params", {}), (base or Params()).replace(estimator="ekf"))
    buses = _buses(path, data.get("buses", {}))
    devices = {n: _device(path, n, t, buses) for n, t in _table(path, "devices", data.get("devices", {})).items()}
    robot = RobotFile(path, name, params, devices, buses,
                      (r["start_x_m"], r["start_y_m"], math.radians(r["start_psi_deg"])), r["startup_timeout_s"], bench)
    for role in REQUIRED_ROLES:
        if robot.by_role(role) is None:
            fits = [n for n, d in DRIVERS.items() if role in d.roles]
            raise RobotFileError(path, "devices", f"no device gives the {role} ({ROLES[role]}): add a "
                                 f"[devices.{role}] table with driver = {' or '.join(map(repr, fits))}")
    for role in ROLES:
        holders = [d.name for d in devices.values() if role in d.roles]
        if len(holders) > 1:
            raise RobotFileError(path, f"devices.{holders[1]}", f"a second device giving the {role} "
                                 f"(devices.{holders[0]} gives it already)")
    check_wall(robot)
    return robot


def check_wall(robot: RobotFile, params: Params | None = None) -> None:
    """Refuses (RobotFileError, the keys and the figures) what would drop the robot off its
    wall, on ``params`` (default the file's; robot_devices checks those in effect, --set
    included): a fan that cannot hold Ks x dp_min on every heading (PARAM_SET's check,
    companion/mavlink/param_safety.py); unless ``bench``: fs_dp_action other than 'stop' (only
    it brings full suction when the chamber is short; 'hold' and 'none' leave the fan at a
    set-point already failing) and esc_timeout_s > 0 (the VESC releases the fan whenever the
    companion is down: companion/drivers/vesc_can.py)."""
    from companion.mavlink.param_safety import fan_capacity_pa, worst_setpoint
    p, path = params if params is not None else robot.params, robot.path
    cap, (need, at) = fan_capacity_pa(p), worst_setpoint(p)
    if need > cap:
        raise RobotFileError(path, "params.fan", f"the fan cannot hold the robot: Ks x dp_min {need:.0f} Pa at heading "
                             f"{at:.0f} deg > fan_k_pa_per_rpm2 x fan_max_rpm^2 / (1 + leak_amp) = "
                             f"{p.fan_k_pa_per_rpm2:g} x {p.fan_max_rpm:g}^2 / {1 + p.leak_amp:g} = {cap:.0f} Pa (Ks "
                             f"{p.Ks:g}; dp_min from [params.robot] and [params.wall])")
    fan, bench = robot.by_role("fan"), "; set bench = true in [robot] for a robot that is not on a wall"
    t = fan.calibration.get("esc_timeout_s", 0.0)
    if not robot.bench and p.fs_dp_action != "stop":
        raise RobotFileError(path, "params.failsafe.fs_dp_action", f"{p.fs_dp_action!r} on a wall: only 'stop' "
                             f"brings full suction when the chamber is below dp_min{bench}")
    if not robot.bench and t > 0.0:
        raise RobotFileError(path, f"devices.{fan.name}.calibration.esc_timeout_s", f"{t:g} s on a wall: a VESC with "
                             "its command timeout on releases the fan whenever the companion is down and the robot "
                             f"falls; set its App Timeout to 0 and declare 0{bench}")


# --- ports ------------------------------------------------------------------------------------
def _check_tty(path, key: str, tty: str) -> None:
    try:
        st = os.stat(tty)
    except FileNotFoundError:
        raise RobotFileError(path, key, f"{tty} does not exist (device unplugged, or another name: "
                             "ls /dev/serial/by-id)") from None
    except OSError as e:
        raise RobotFileError(path, key, f"{tty}: {e.strerror}") from None
    if not stat.S_ISCHR(st.st_mode):
        raise RobotFileError(path, key, f"{tty} is not a character device (not a serial port)")
    try:
        fd = os.open(tty, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    except OSError as e:  # EACCES: not in group dialout
        raise RobotFileError(path, key, f"{tty}: {e.strerror} (the companion's user needs group dialout)") from None
    try:
        if not os.isatty(fd):
            raise RobotFileError(path, key, f"{tty} is not a tty")
    finally:
        os.close(fd)


def _check_bus(path, b: Bus) -> None:
    key = f"buses.{b.name}.spec"
    kind, dev = _parse_spec(b.kind, b.spec)  # checked when the file was read
    if b.kind == "can":
        dev = dev["channel"]
        if kind == "slcan":
            _check_tty(path, key, dev)
        elif kind == "socketcan" and not os.path.exists(f"/sys/class/net/{dev}"):
            raise RobotFileError(path, key, f"no network interface {dev!r} (ip link show; ip link set "
                                 f"{dev} up type can bitrate 1000000)")
        return
    if kind == "unix":  # the emulator's I2C bus (sitl/devices)
        if not (os.path.exists(dev) and stat.S_ISSOCK(os.stat(dev).st_mode)):
            raise RobotFileError(path, key, f"{dev} is not a Unix socket (is the emulator running?)")
        return
    if not os.path.exists(dev):
        raise RobotFileError(path, key, f"{dev} does not exist (i2c-dev not loaded, or another bus number)")
    if not stat.S_ISCHR(os.stat(dev).st_mode):
        raise RobotFileError(path, key, f"{dev} is not a character device")
    if not os.access(dev, os.R_OK | os.W_OK):
        raise RobotFileError(path, key, f"{dev}: permission denied (the companion's user needs group i2c)")


def check_ports(robot: RobotFile, names: Iterable[str] | None = None) -> None:
    """Each serial port a tty, each bus present, of the devices ``names`` (default: all) and
    the buses they are on; raises RobotFileError naming the key."""
    devices = [robot.devices[n] for n in names] if names is not None else list(robot.devices.values())
    for d in devices:
        if d.port is not None:
            _check_tty(robot.path, f"devices.{d.name}.port", d.port)
    for b in robot.buses.values():
        if any(d.bus == b.name for d in devices):
            _check_bus(robot.path, b)
