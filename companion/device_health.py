"""Each device's health aboard: its first good reading, its silences and its faults.

A reading is good when it is plausible (``plausible``: finite, within what the robot on its
wall can show); an implausible one is dropped before the estimator and counted. A device is
- ``waiting`` until its first good reading (the companion does not report ready before every
  device has given one: ``DeviceHealth.ready``),
- ``ok`` while good readings keep coming (within ``fs_dev_silent_s``) and its driver reports
  no fault,
- ``silent`` once none has come for fs_dev_silent_s, ``faulted`` while its driver reports one
  (``driver_fault``: the driver's ``fault``, or ``status.fault`` of a motor controller),
  ``gone`` while its port is closed and being re-opened (companion/robot_devices.py).
Every change of state is an event (severity, text) for the companion's log and STATUSTEXT;
``faults`` names the devices silent, faulted or gone, not those still waiting for their first
reading (the device failsafe, companion/failsafe.py, and the pre-arm check read it: start-up
waits for the others, ``ready``), and ``unhealthy_bits`` the SYS_STATUS sensor bits of every
device not ok, waiting included.
Records are stamped on the host's clock (companion/drivers/__init__.py); so is ``now``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

from common.messages import EncoderMeasurement, ImuMeasurement, PressureMeasurement, UwbMeasurement
from companion.mavlink.telemetry import (MAV_ACCEL, MAV_AHRS, MAV_DIFF_PRESSURE, MAV_GYRO, MAV_MOTORS,
                                         MAV_POSITION)

#: what each role's failure takes away from the SYS_STATUS health (the UWB tag is the position
#: source), in the bits companion/mavlink/telemetry.py reports
ROLE_BITS = {"uwb": MAV_POSITION, "imu": MAV_GYRO | MAV_ACCEL | MAV_AHRS, "gauge": MAV_DIFF_PRESSURE,
             "tracks": MAV_MOTORS, "encoders": 0, "fan": MAV_MOTORS | MAV_DIFF_PRESSURE}

UWB_MARGIN_M = 2.0  # beyond the wall's bounds a fix is a reflection or a wrong origin
ACCEL_BAND = (0.5, 1.5)  # |specific force| / g of a robot holding on a wall (it cannot fall or fly)
DP_RANGE_PA = (-2000.0, 50000.0)  # chamber: a little overpressure when the fan stops, far below a bar
OMEGA_MARGIN = 2.0  # encoders: up to twice the motors' limit


def plausible(rec: Any, p) -> bool:
    """A reading the robot on its wall can give (``p``: Params)."""
    if isinstance(rec, UwbMeasurement):
        return (math.isfinite(rec.x_m) and math.isfinite(rec.y_m)
                and p.wall_x_min_m - UWB_MARGIN_M <= rec.x_m <= p.wall_x_max_m + UWB_MARGIN_M
                and p.wall_y_min_m - UWB_MARGIN_M <= rec.y_m <= p.wall_y_max_m + UWB_MARGIN_M)
    if isinstance(rec, ImuMeasurement):
        f = math.sqrt(rec.accel_x_mps2 ** 2 + rec.accel_y_mps2 ** 2 + rec.accel_z_mps2 ** 2)
        return (math.isfinite(rec.yaw_rad) and math.isfinite(rec.yaw_rate_rps) and abs(rec.yaw_rate_rps) < 35.0
                and ACCEL_BAND[0] * p.g <= f <= ACCEL_BAND[1] * p.g)  # 35 rad/s: a 2000 deg/s gyro's range
    if isinstance(rec, PressureMeasurement):
        return math.isfinite(rec.dp_pa) and DP_RANGE_PA[0] <= rec.dp_pa <= DP_RANGE_PA[1]
    if isinstance(rec, EncoderMeasurement):
        lim = OMEGA_MARGIN * p.motor_omega_max_rps
        return all(math.isfinite(w) and abs(w) <= lim for w in (rec.omega1_rps, rec.omega2_rps))
    return False


def driver_fault(drv: Any) -> str:
    """The fault a driver reports ('' for none): ``drv.fault`` (an attribute, or a method
    asked with no argument: VescFan.fault()), else ``drv.status.fault``."""
    f = getattr(drv, "fault", None)
    if f is None:
        f = getattr(getattr(drv, "status", None), "fault", None)
    if callable(f):
        f = f()
    if not f:
        return ""
    return f if isinstance(f, str) else f"fault {f!r}"


@dataclass
class DeviceState:
    name: str
    roles: tuple[str, ...]
    state: str = "waiting"  # waiting | ok | silent | faulted | gone
    last_good_s: float = math.nan  # host time of the last good reading
    first_good_s: float = math.nan
    good: int = 0
    implausible: int = 0
    fault: str = ""


class DeviceHealth:
    """The devices' states. ``DeviceHealth(p, {name: roles}, clock)``; ``saw`` each reading,
    ``update(drivers)`` once a period; ``events`` collects what changed."""

    def __init__(self, p, devices: dict[str, tuple[str, ...]], clock: Callable[[], float]) -> None:
        self.p, self.clock = p, clock
        self.devices = {n: DeviceState(n, tuple(r)) for n, r in devices.items()}
        self.t0 = clock()
        self.faults: tuple[str, ...] = ()
        self.unhealthy_bits = 0
        self.events: list[tuple[str, str]] = []
        self._ready_said = False

    def saw(self, name: str, recs: list) -> list:
        """The plausible ones of a device's readings (counted); the others are dropped."""
        d = self.devices[name]
        good = [plausible(r, self.p) for r in recs]
        out = [r for r, g in zip(recs, good) if g]
        if len(out) < len(recs):
            dropped = [r for r, g in zip(recs, good) if not g]
            d.implausible += len(dropped)
            if d.implausible == len(dropped):  # the first: say it once, the count is kept
                self.events.append(("warning", f"device {name}: implausible reading dropped ({dropped[0]!r:.80})"))
        if out:
            d.good += len(out)
            d.last_good_s = self.clock()
            if math.isnan(d.first_good_s):
                d.first_good_s = d.last_good_s
        return out

    def saw_status(self, name: str, t_s: float) -> None:
        """A device with no readings of its own (a motor controller) answered at host time t_s."""
        d = self.devices[name]
        if math.isfinite(t_s) and not t_s <= d.last_good_s:
            d.good += 1
            d.last_good_s = t_s
            if math.isnan(d.first_good_s):
                d.first_good_s = t_s

    def update(self, drivers: dict[str, Any], gone: set[str] = frozenset()) -> None:
        now = self.clock()
        silent_s = self.p.fs_dev_silent_s
        for name, d in self.devices.items():
            d.fault = driver_fault(drivers.get(name))
            if name in gone:
                new = "gone"
            elif d.fault:
                new = "faulted"
            elif math.isnan(d.last_good_s):
                new = "waiting" if d.state == "waiting" else "silent"
            elif now - d.last_good_s > silent_s:
                new = "silent"
            else:
                new = "ok"
            if new != d.state:
                self._changed(d, new, now)
        bad = [d for d in self.devices.values() if d.state != "ok"]
        self.faults = tuple(d.name for d in bad if d.state != "waiting")
        bits = 0
        for d in bad:
            for r in d.roles:
                bits |= ROLE_BITS.get(r, 0)
        self.unhealthy_bits = bits
        if not self._ready_said and self.ready:
            self._ready_said = True
            self.events.append(("info", f"devices ready after {now - self.t0:.2f} s: " +
                                ", ".join(f"{d.name} {d.first_good_s - self.t0:.2f} s" for d in self.devices.values())))

    def _changed(self, d: DeviceState, new: str, now: float) -> None:
        old, d.state = d.state, new
        if new == "ok":
            if old != "waiting":
                self.events.append(("info", f"device {d.name}: ok again"))
            return
        # not "waiting": update() never moves a device into it, a device only starts there
        why = {"silent": f"silent for {self.p.fs_dev_silent_s:g} s" if old != "waiting" else "silent",
               "faulted": f"fault: {d.fault}", "gone": "port closed, re-opening"}[new]
        self.events.append(("error", f"device {d.name}: {why}"))

    @property
    def ready(self) -> bool:
        """Every device has given a good reading and none is silent or faulted now."""
        return all(d.state == "ok" for d in self.devices.values())

    def waiting_for(self) -> list[str]:
        return [f"{d.name} ({d.state}{': ' + d.fault if d.fault else ''}"
                f"{f', {d.implausible} implausible' if d.implausible else ''})"
                for d in self.devices.values() if d.state != "ok"]


_SEVERITY = {"error": 3, "warning": 4, "info": 6}  # MAV_SEVERITY of a log severity


def report_events(events: list[tuple[str, str]], say: Callable[[int, str], None]) -> None:
    """The devices' changes of state to the companion's ground stations and its log, each
    once and whole: ``say`` (Companion._say, the vehicle's statustext) logs the text and sends
    it in 50-byte STATUSTEXT chunks (MAVLink 2). ``events`` emptied."""
    for severity, text in events:
        say(_SEVERITY.get(severity, 6), text)
    events.clear()
