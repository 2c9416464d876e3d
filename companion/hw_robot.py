"""The real robot's side of the hardware boundary: a Hardware (companion/hardware.py) composed
of device drivers (companion/drivers/) and the estimator (estimator/ekf.py).

    companion --hardware companion.hw_robot:make_hardware     (UWB tag at WALLCLIMB_UWB,
                                                              e.g. /dev/ttyUSB0[:921600])

Time: hardware time is the injected monotonic clock minus its value at construction. The
drivers stamp their records on that same clock (companion/drivers/__init__.py); read() shifts
them to hardware time before the estimator sees them, so estimates, samples and the
companion's log share one time base starting at 0. Not lockstep: step() does nothing and the
companion's loop (companion/scheduler.py) paces itself on the wall clock.

Chamber pressure: the freshest gauge reading. Before the first one, and once the gauge has
been silent for ``gauge_timeout_s``, read() reports dp_pa = 0.0: no evidence of suction is
treated as none. NaN would be worse than wrong: every comparison with it is False, so the
suction failsafe (dp < dp_min) and the arming check would pass silently and the fan
controller would compute a NaN speed. With 0.0 arming is refused and the suction failsafe
acts (HOLD and full suction) until a gauge shows dp_min.

Driver errors never end the loop; each OSError is counted in ``errors`` (per device) and kept
in ``last_error``. What the companion's failsafes see of them:
- a sensor driver failing stops its records; the estimator's own timeouts and covariance
  growth then report DEGRADED / FAILED as they would for a silent sensor (no stale estimate
  is passed off as fresh, no failure invented);
- a dead gauge: dp_pa falls to 0.0 after gauge_timeout_s (above): the suction failsafe;
- an actuator (track or fan driver) failing, or a non-finite track command (sent as 0, the
  fan written first whatever the tracks do): the robot is not under control, so the sample's
  health is FAILED (StateEstimate: "not usable for control") from the failure until writes
  have succeeded for ``actuator_recover_s``; the pose and twist stay the estimator's. FAILED
  stops the trajectory controller at once, refuses arming, and after fs_persist_s the
  estimator failsafe (the only one a Hardware can reach) acts. The recovery hold-off keeps a
  driver that fails every other write FAILED rather than flickering under the persistence.
  ``fault`` says which actuator.

Devices' health (optional, ``health=`` a companion/device_health.py DeviceHealth, with
``names`` giving each sensor driver's device name): each reading is checked for plausibility
(implausible ones never reach the estimator), and after each read ``device_faults`` names
the devices silent, faulted or gone (the device failsafe and the pre-arm check read it),
``unhealthy_sensors`` the SYS_STATUS bits they clear, and ``device_events`` collects their
changes of state until the companion takes them for its log and STATUSTEXT (report_devices_to).
``--robot FILE`` builds all this from the robot file (companion/robot_devices.py).
This module never imports sitl/.
"""

from __future__ import annotations

import dataclasses
import errno
import math
import os
import time
from typing import Callable

from companion.device_health import report_events
from companion.drivers import FanDriver, SensorDriver, TrackDriver
from companion.hardware import HardwareSample
from common.messages import Health, PressureMeasurement, TrackCommand
from companion.params import Params
from estimator.ekf import Estimator

UWB_ENV = "WALLCLIMB_UWB"
UWB_BAUD = 921600  # the LinkTrack's default
MAX_DRAIN_CALLS = 8  # per driver per read: a device streaming faster than we read cannot starve the loop


class MissingDriverError(RuntimeError):
    """A robot was asked for without a driver for some of its devices (not given to
    make_hardware, or its module not importable); ``missing`` names them."""

    def __init__(self, missing: list[str]) -> None:
        self.missing = missing
        super().__init__("companion.hw_robot: no driver for the " + "; ".join(missing) +
                         ". The drivers this tree has are companion/robot_file.py DRIVERS: "
                         "`companion --robot FILE` builds them from a robot file; make_hardware "
                         "takes them as keyword arguments (imu=, gauge=, encoders=, tracks=, fan=)")


class RobotHardware:
    """Hardware over real drivers. ``RobotHardware(params, sensors, tracks, fan, (x, y, psi))``.

    After each read: ``records`` (the records taken, in hardware time), ``gauge_pa`` and
    ``gauge_t_s`` (the freshest gauge reading, NaN before the first). After each write: ``cmd``
    (omega1, omega2, fan_rpm as asked). Always: ``errors``, ``last_error``, ``fault``.
    """

    lockstep = False

    def __init__(self, p: Params, sensors: list[SensorDriver], tracks: TrackDriver, fan: FanDriver,
                 pose: tuple[float, float, float], *, clock: Callable[[], float] = time.monotonic,
                 gauge_timeout_s: float = 0.5, actuator_recover_s: float = 0.5,
                 health=None, names: list[str] | None = None, actuator_names: tuple[str, str] = ("tracks", "fan"),
                 owned: tuple = ()) -> None:
        if p.estimator != "ekf":
            raise ValueError(f"estimator={p.estimator!r}: a robot has no truth to give the controllers; "
                             "RobotHardware runs the EKF (set estimator=ekf)")
        self.p = p
        self.sensors = list(sensors)
        self.tracks, self.fan = tracks, fan
        self.clock = clock
        self.gauge_timeout_s, self.actuator_recover_s = gauge_timeout_s, actuator_recover_s
        self._t0 = clock()
        self.estimator = Estimator(p, initial=tuple(pose), t_s=0.0)
        self.records: list = []
        self.gauge_pa = float("nan")
        self.gauge_t_s = float("nan")
        self.cmd: tuple[float, float, float] | None = None
        self.errors = {"sensor": 0, "tracks": 0, "fan": 0}
        self.last_error: tuple[float, str, OSError] | None = None  # (hardware time, device, error)
        self._failing: dict[str, float] = {}  # actuator -> hardware time of its last failure
        self._closed = False
        self.health = health
        self.names = list(names) if names is not None else [f"sensor{i}" for i in range(len(self.sensors))]
        self.tracks_name, self.fan_name = actuator_names
        self.owned = tuple(owned)  # closed last (buses the drivers share)
        self.device_faults: tuple[str, ...] = ()
        self.unhealthy_sensors = 0
        self.device_events: list[tuple[str, str]] = []  # not yet reported (report_devices_to)
        self._report: Callable[[int, str], None] | None = None  # Companion._say, once given

    # --- Hardware ---------------------------------------------------------------------------
    def now(self) -> float:
        return self.clock() - self._t0

    @property
    def clock_origin_s(self) -> float:
        """The clock's reading at hardware time 0 (host monotonic time aboard)."""
        return self._t0

    def read(self) -> HardwareSample:
        recs: list = []
        health = self.health
        for name, drv in zip(self.names, self.sensors):
            try:
                for _ in range(MAX_DRAIN_CALLS):  # measurements(0.0) never blocks
                    got = drv.measurements(0.0)
                    if not got:
                        break
                    recs += health.saw(name, got) if health is not None else got
            except OSError as e:  # unplugged, hung up: its silence is the estimator's to judge
                self._error("sensor", e)
        if health is not None:
            self._update_health()
        t0, est = self._t0, self.estimator
        for i, r in enumerate(recs):
            r = recs[i] = dataclasses.replace(r, t_s=r.t_s - t0)  # host clock -> hardware time
            est.update(r)
            # the freshest finite reading (a NaN gauge value is no evidence of suction)
            if isinstance(r, PressureMeasurement) and math.isfinite(r.dp_pa) and not r.t_s < self.gauge_t_s:
                self.gauge_pa, self.gauge_t_s = r.dp_pa, r.t_s
        self.records = recs
        t = self.now()
        est.predict(t)
        e = est.estimate()
        if self.fault:
            e = dataclasses.replace(e, health=Health.FAILED)
        fresh = t - self.gauge_t_s <= self.gauge_timeout_s  # False while NaN
        return HardwareSample(t, e, self.gauge_pa if fresh else 0.0)

    @property
    def fan_rpm_sent(self) -> float | None:
        """The fan command last written (None before any; companion/hardware.py)."""
        return None if self.cmd is None else self.cmd[2]

    def write(self, track: TrackCommand, fan_rpm: float) -> None:
        """Both set-points every period (a motor controller's watchdog sees us alive). The fan
        first: nothing the tracks do keeps it from its set-point. A non-finite track command
        (a controller gone wrong) is sent as 0 (the tracks brake) and counted as the tracks
        failing, so the sample is FAILED and the failsafe acts."""
        w1, w2 = track.omega1_rps, track.omega2_rps
        self.cmd = (w1, w2, fan_rpm)
        self._actuate("fan", self.fan.set_rpm, fan_rpm)
        if not (math.isfinite(w1) and math.isfinite(w2)):
            self._fail("tracks", OSError(errno.EINVAL, f"non-finite track command ({w1!r}, {w2!r}) rad/s: sent 0"))
            w1 = w2 = 0.0
        self._actuate("tracks", self.tracks.set_speeds, w1, w2)

    def arm_tracks(self) -> None:
        """The track controllers armed now, at velocity 0 (TrackDriver.start, for a driver that
        has one; companion/robot_devices.py calls it as soon as they are open): an ODrive axis
        left idle lets its track turn freely. A failure is counted as a write's is."""
        start = getattr(self.tracks, "start", None)
        if start is not None:
            self._actuate("tracks", start)

    def step(self, dt_s: float) -> None:
        """Nothing: real time passes on its own and the companion's loop waits for it."""

    def close(self) -> None:
        """Tracks stopped, sensor drivers closed. The fan is left at its last set-point: on a
        wall the suction is what holds the robot (never stop the fan here)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.tracks.stop()
        except OSError as e:
            self._error("tracks", e)
        for drv in [*self.sensors, *self.owned]:
            try:
                drv.close()
            except OSError as e:
                self._error("sensor", e)

    def _update_health(self) -> None:
        h = self.health
        st = getattr(self.fan, "status", None)  # a fan controller's answers are its readings
        if st is not None and self.fan_name in h.devices:
            h.saw_status(self.fan_name, getattr(st, "last_rx_s", math.nan))
        drivers = dict(zip(self.names, self.sensors))
        drivers.setdefault(self.tracks_name, self.tracks)
        drivers.setdefault(self.fan_name, self.fan)
        h.update(drivers, {n for n, d in drivers.items() if getattr(d, "gone", False)})
        self.device_faults, self.unhealthy_sensors = h.faults, h.unhealthy_bits
        if h.events:
            self.device_events += h.events
            h.events.clear()
            if self._report is not None:
                report_events(self.device_events, self._report)

    def report_devices_to(self, say: Callable[[int, str], None]) -> None:
        """The devices' changes of state, from now on (and those kept so far), to the companion's
        ground stations and its log (``say``: Companion._say; companion/app.py calls it)."""
        self._report = say
        report_events(self.device_events, say)

    # --- errors -----------------------------------------------------------------------------
    @property
    def fault(self) -> tuple[str, ...]:
        """The actuators that failed within actuator_recover_s (the sample's health is FAILED)."""
        t = self.now()
        return tuple(k for k, t_fail in self._failing.items() if t - t_fail < self.actuator_recover_s)

    def _actuate(self, device: str, fn: Callable, *args: float) -> None:
        try:
            fn(*args)
        except OSError as e:
            self._fail(device, e)

    def _fail(self, device: str, e: OSError) -> None:
        self._error(device, e)
        self._failing[device] = self.now()

    def _error(self, device: str, e: OSError) -> None:
        self.errors[device] += 1
        self.last_error = (self.now(), device, e)


def parse_serial(spec: str, baud: int = UWB_BAUD) -> tuple[str, int]:
    """'/dev/ttyUSB0' or '/dev/ttyUSB0:921600' -> (path, baud)."""
    path, sep, tail = spec.rpartition(":")
    if sep and tail.isdigit():
        return path, int(tail)
    return spec, baud


def make_hardware(params: Params, *, uwb: SensorDriver | None = None, imu: SensorDriver | None = None,
                  gauge: SensorDriver | None = None, encoders: SensorDriver | None = None,
                  tracks: TrackDriver | None = None, fan: FanDriver | None = None,
                  x_m: float = 1.0, y_m: float = 1.0, psi_rad: float = math.pi / 2,
                  clock: Callable[[], float] = time.monotonic, **kw) -> RobotHardware:
    """``companion --hardware companion.hw_robot:make_hardware``: the UWB tag at $WALLCLIMB_UWB
    (nlink.SerialReader), the other devices as keyword arguments: drivers the caller built
    (companion/drivers/; ``companion --robot FILE`` builds them all from a robot file,
    companion/robot_devices.py). Without one this fails naming each one missing (a robot that
    cannot read its heading or suction, or drive its tracks or fan, must not start). ``encoders`` may be
    absent (the estimator then runs DEGRADED 'enc'). The pose seeds the estimator (the default
    is the shipped scenarios' start); the rest of ``kw`` goes to RobotHardware."""
    if params.estimator != "ekf":  # refuse before opening any device
        raise ValueError(f"estimator={params.estimator!r}: a robot has no truth; set estimator=ekf")
    spec = os.environ.get(UWB_ENV)
    missing = [name for name, ok in (
        (f"UWB tag (set {UWB_ENV}=/dev/ttyUSB0[:baud])", uwb is not None or spec),
        ("IMU (heading, yaw rate, gravity)", imu is not None),
        ("chamber pressure gauge", gauge is not None),
        ("track motor controller", tracks is not None),
        ("fan controller", fan is not None)) if not ok]
    if missing:
        raise MissingDriverError(missing)
    opened = None
    if uwb is None:
        from companion.drivers.nlink import SerialReader
        path, baud = parse_serial(spec)
        uwb = opened = SerialReader(path, baud, clock=clock)  # stamps on the hardware's own clock
    sensors = [d for d in (uwb, imu, gauge, encoders) if d is not None]
    try:
        return RobotHardware(params, sensors, tracks, fan, (x_m, y_m, psi_rad), clock=clock, **kw)
    except Exception:
        if opened is not None:  # ours to close; the caller's drivers are the caller's
            opened.close()
        raise
