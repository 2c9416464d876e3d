"""The robot file's devices opened, their health watched, and the companion started on them
only once each has given a good reading.

    companion --robot examples/paper_robot.toml

``open_robot(robot, params)`` checks the ports (companion/robot_file.py check_ports), opens
the buses once (one CanPort for every driver on a CAN bus: companion/drivers/can_bus.py),
builds each driver from its table (``BUILDERS``, the constructor shapes of the devices plan),
the tracks and the fan first (below), and composes them with the estimator into a
RobotHardware (companion/hw_robot.py) watched by a DeviceHealth (companion/device_health.py). ``wait_ready`` then reads the devices until
every one has given a plausible reading, within the robot file's startup_timeout_s: a robot
that cannot see where it is, or drive its tracks and fan, must not say it is ready.

Nothing is left uncommanded meanwhile (the robot may be hanging on the wall across a
companion restart). The tracks and the fan are opened before any other device is checked or
opened, and commanded at once: the tracks armed (TrackDriver.start: an ODrive axis whose
watchdog expired while the companion was down is IDLE, its track free, and the robot rolls
down) and told velocity 0, then again on every poll; the fan too, by the rule the companion itself follows when it has no evidence of suction
(``StartupFan``): full speed, fan_max_rpm, while the chamber pressure is unknown or below
dp_min (the suction failsafe's 'stop', fs_dp_action; no persistence: nothing is driving);
else the holding speed (the suction set-point's steady fan speed, as ControlCore's
holding_fan_rpm) of the heading that needs most: the heading is not known before the IMU
has spoken, so dp_min is taken at that heading too.

Serial devices are re-opened when they come back (``Reopening``: a USB adapter unplugged and
replugged, its tty gone and back); a CAN bus is not (SocketCAN recovers from bus-off by
itself with ``restart-ms``; an SLCAN adapter gone takes both motor controllers with it, and
the device failsafe holds the robot).
This module never imports sitl/.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

from common.messages import TrackCommand
from companion import skid
from companion.device_health import DeviceHealth
from companion.hw_robot import MissingDriverError, RobotHardware
from companion.mavlink.param_safety import HEADINGS
from companion.params import Params
from companion.robot_file import DRIVERS, Device, RobotFile, check_ports, check_wall
from companion.suction import SuctionController

REOPEN_S = 1.0  # a gone serial device is tried again this often
READY_POLL_S = 0.01


class Reopening:
    """A serial SensorDriver that is closed when its device goes (OSError) and re-opened,
    every ``retry_s``, once it can be (by ``reopener``, default ``opener``: a device already
    configured at the first open need not be again). ``gone`` while closed; ``lost``,
    ``reopened`` count."""

    def __init__(self, opener: Callable[[], Any], clock: Callable[[], float], retry_s: float = REOPEN_S,
                 reopener: Callable[[], Any] | None = None) -> None:
        self.opener, self.clock, self.retry_s = reopener or opener, clock, retry_s
        self.drv = opener()
        self.lost = self.reopened = 0
        self._next_try = -math.inf

    @property
    def gone(self) -> bool:
        return self.drv is None

    def __getattr__(self, name: str):  # stats, fault, path: the driver's own
        drv = self.__dict__.get("drv")
        if drv is None:
            raise AttributeError(name)
        return getattr(drv, name)

    def fileno(self) -> int:
        return self.drv.fileno() if self.drv is not None else -1

    def measurements(self, timeout_s: float = 0.0) -> list:
        if self.drv is None:
            now = self.clock()
            if now < self._next_try:
                return []
            self._next_try = now + self.retry_s
            try:
                self.drv = self.opener()
            except OSError:
                return []
            self.reopened += 1
        try:
            return self.drv.measurements(timeout_s)
        except OSError:
            self.lost += 1
            self._drop()
            raise  # RobotHardware counts it

    def _drop(self) -> None:
        try:
            self.drv.close()
        except OSError:
            pass
        self.drv = None
        self._next_try = self.clock() + self.retry_s

    def close(self) -> None:
        if self.drv is not None:
            self.drv.close()
            self.drv = None


class _Buses:
    """Each CAN [buses] table opened once, on first use (an I2C bus is the gauge's own: _bmp3xx)."""

    def __init__(self, robot: RobotFile, params: Params, clock: Callable[[], float]) -> None:
        self.robot, self.params, self.clock = robot, params, clock
        self.open: dict[str, Any] = {}

    def get(self, name: str):
        if name not in self.open:
            from companion.drivers.can_bus import open_can
            self.open[name] = open_can(self.robot.buses[name].spec, clock=self.clock)
        return self.open[name]


def _nlink(d: Device, buses: _Buses, clock, reopen: bool = False):
    from companion.drivers.nlink import SerialReader
    c = d.calibration
    return SerialReader(d.port, d.options["baud"], clock=clock, latency_s=c["latency_s"],
                        origin_m=(c["origin_x_m"], c["origin_y_m"]), yaw_rad=math.radians(c["yaw_deg"]))


def _witmotion(d: Device, buses: _Buses, clock, reopen: bool = False):
    from companion.drivers.witmotion import WitMotionImu
    # re-opened (replugged): configured at the first open already; configuring again would hold
    # the loop ~0.7 s (the commands' gaps) and rewrite the sensor's flash at every replug
    return WitMotionImu(d.port, baud=d.options["baud"], clock=clock, configure=not reopen,
                        wall_inclination_deg=buses.params.gamma_deg, **d.calibration)


def _bmp3xx(d: Device, buses: _Buses, clock):
    from companion.drivers.baro_gauge import open_gauge  # it opens (and owns) the I2C bus
    return open_gauge(buses.robot.buses[d.bus].spec, chamber_addr=d.options["chamber_address"],
                      ambient_addr=d.options["ambient_address"], clock=clock, **d.calibration)


def _odrive_can(d: Device, buses: _Buses, clock):
    from companion.drivers.odrive_can import ODriveTracks
    return ODriveTracks(buses.get(d.bus), d.options["left_node"], d.options["right_node"], clock=clock,
                        **d.calibration)


def _vesc_can(d: Device, buses: _Buses, clock):
    from companion.drivers.vesc_can import VescFan
    return VescFan(buses.get(d.bus), d.options["controller_id"], clock=clock, max_rpm=buses.params.fan_max_rpm,
                   **d.calibration)


BUILDERS = {"nlink": _nlink, "witmotion": _witmotion, "bmp3xx": _bmp3xx,
            "odrive_can": _odrive_can, "vesc_can": _vesc_can}
assert set(BUILDERS) == set(DRIVERS)


def _build(d: Device, buses: _Buses, clock, path=None):
    """One device's driver; a driver not in this tree is a MissingDriverError naming it.
    ``path`` (the robot file's) is not used: callers that pass it may."""
    build = BUILDERS[d.driver]
    try:
        if DRIVERS[d.driver].attach == "serial":
            return Reopening(lambda: build(d, buses, clock), clock,
                             reopener=lambda: build(d, buses, clock, reopen=True))
        return build(d, buses, clock)
    except ImportError as e:
        raise MissingDriverError([f"devices.{d.name}: driver {d.driver!r} ({DRIVERS[d.driver].module}): "
                                  f"{e}"]) from None


def _command_at_once(tracks, fan, p: Params) -> bool:
    """What wait_ready sends first, sent as soon as the tracks and the fan are open: the
    tracks armed (TrackDriver.start, for a driver that has one), the fan at StartupFan's speed
    before any reading, the tracks at velocity 0. Each is sent whatever the others do (an
    OSError is not raised); returns whether the arming went out (if not, open_robot arms
    again through RobotHardware, which counts a failure as a write's)."""
    start = getattr(tracks, "start", None)
    armed = start is None or _sent(start)
    _sent(fan.set_rpm, StartupFan(p).rpm(None))  # a failure: wait_ready's first write sends it again, counted
    _sent(tracks.set_speeds, 0.0, 0.0)
    return armed


def _sent(fn: Callable, *args: float) -> bool:
    try:
        fn(*args)
    except OSError:
        return False
    return True


def open_robot(robot: RobotFile, params: Params | None = None, *,
               clock: Callable[[], float] = time.monotonic) -> RobotHardware:
    """The robot file's devices opened and composed (not yet waited for: wait_ready).

    The tracks and the fan come first: their ports checked, their bus opened, and commanded
    at once (``_command_at_once``); only then are the other devices' ports checked and the
    devices opened (the IMU's configuration alone holds 0.5 s), so that a serial device
    missing or slow to open never leaves the tracks idle. If one fails, its error is raised
    and what was opened is closed, with nothing sent to the tracks or the fan: they stay as
    commanded (their drivers' close() sends nothing; until the companion starts again the VESC
    holds the fan's set-point, and the ODrive axes velocity 0 unless their watchdog is on:
    README, "Running aboard")."""
    p = params if params is not None else robot.params
    if p.estimator != "ekf":
        raise ValueError(f"estimator={p.estimator!r}: a robot has no truth; set estimator=ekf")
    check_wall(robot, p)  # on the parameters in effect (--set may have changed the file's)
    skid.warm()  # the compiled skid turn (0.4-2.3 s) loaded before any device is commanded
    tracks_name, fan_name = robot.by_role("tracks").name, robot.by_role("fan").name
    actuators = list(dict.fromkeys((tracks_name, fan_name)))
    buses = _Buses(robot, p, clock)
    built: dict[str, Any] = {}
    try:
        check_ports(robot, actuators)
        for name in actuators:
            built[name] = _build(robot.devices[name], buses, clock)
        tracks, fan = built[tracks_name], built[fan_name]
        armed = _command_at_once(tracks, fan, p)
        rest = [n for n in robot.devices if n not in built]
        check_ports(robot, rest)
        for name in rest:
            built[name] = _build(robot.devices[name], buses, clock)
        built = {n: built[n] for n in robot.devices}  # the file's order
        # read every period: the sensors, and a motor controller whose measurements() polls its status
        # (VescFan: no records, its status answers are how we know it is there)
        sensing = [n for n, drv in built.items() if hasattr(drv, "measurements")]
        health = DeviceHealth(p, {n: robot.devices[n].roles for n in sensing}, clock)
        hw = RobotHardware(p, [built[n] for n in sensing], tracks, fan, robot.start, clock=clock,
                           health=health, names=sensing, actuator_names=(tracks_name, fan_name),
                           owned=tuple(buses.open.values()))
        if not armed:
            hw.arm_tracks()  # again: never left idle (free) while the other devices are awaited
        return hw
    except BaseException:
        for drv in built.values():
            getattr(drv, "close", lambda: None)()
        for b in buses.open.values():
            b.close()
        raise


class StartupFan:
    """The fan's set-point while the devices are awaited (the module docstring's rule)."""

    def __init__(self, p: Params) -> None:
        self.p = p
        suction = SuctionController(p)
        self.dp_min_pa = self.hold_rpm = -math.inf  # the suction failsafe's threshold, the holding speed
        for k in range(HEADINGS):
            sp, dp_min = suction.setpoint(2.0 * math.pi * k / HEADINGS)
            self.dp_min_pa = max(self.dp_min_pa, dp_min)
            self.hold_rpm = max(self.hold_rpm, suction.initial_fan_rpm(sp))

    def rpm(self, dp_pa: float | None) -> float:
        """``dp_pa``: the last sample's chamber pressure (None before any: unknown; the robot's
        Hardware reports 0.0 with no fresh gauge reading, which is below dp_min)."""
        if self.p.fs_dp_action == "stop" and not (dp_pa is not None and dp_pa >= self.dp_min_pa):
            return self.p.fan_max_rpm
        return self.hold_rpm


def wait_ready(hw: RobotHardware, timeout_s: float, *, sleep: Callable[[float], None] = time.sleep) -> float:
    """Read the devices until every one is ready, the tracks at velocity 0 and the fan at
    StartupFan's set-point after every poll (and once before the first); returns the seconds
    it took. Raises TimeoutError naming the devices that were not ready, after timeout_s
    (hardware time)."""
    fan = StartupFan(hw.p)
    t0 = hw.now()
    hw.write(TrackCommand(t0, 0.0, 0.0), fan.rpm(None))  # before anything is read
    while True:
        s = hw.read()
        hw.write(TrackCommand(s.t_s, 0.0, 0.0), fan.rpm(s.dp_pa))
        if hw.health.ready:
            return hw.now() - t0
        if hw.now() - t0 > timeout_s:
            raise TimeoutError(f"devices not ready after {timeout_s:g} s: " + "; ".join(hw.health.waiting_for()))
        sleep(READY_POLL_S)


def make_robot_hardware(robot: RobotFile, params: Params | None = None, *,
                        clock: Callable[[], float] = time.monotonic, say=lambda sev, text: None) -> RobotHardware:
    """``companion --robot``: open, then wait for every device (closing them if they fail)."""
    hw = open_robot(robot, params, clock=clock)
    try:
        took = wait_ready(hw, robot.startup_timeout_s)
    except BaseException:
        hw.close()
        raise
    say("info", f"{robot.name}: every device ready in {took:.2f} s")
    return hw
