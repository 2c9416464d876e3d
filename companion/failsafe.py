"""Failsafes, declared: trigger, persistence, action (ArduPilot Rover is the reference: a
condition must persist before it acts; for a wall robot the safe state keeps the suction).

Actions
- 'hold': mode HOLD: tracks stopped, suction at its set-point.
- 'stop': mode HOLD and full suction (fan at fan_max_rpm) until the condition clears.
- 'none': reported only.
Every trigger and clearing raises a STATUSTEXT and is logged. The mission-done event is not
a fault and is handled by the mission executor (action: HOLD). The ground-station failsafe
watches the heartbeat of the station in control (companion/mavlink/gcs_control.py), not
anyone's. The actions and persistences are robot configuration, read-only over MAVLink.

Arming checks (``prearm_refusal``, as ArduPilot's pre-arm checks): arming is refused, with
the reason, while the chamber is below dp_min, the estimator is not healthy (FAILED;
DEGRADED, predicting on a late sensor, still arms), the robot is beyond the geofence (as the
fence failsafe sees it: companion/mavlink/fence_protocol.py), a device aboard is silent or faulted
(companion/device_health.py), there is no commanding ground station
(over MAVLink: the station asking was not heard; the no-link LocalLink has no such check)
or a mission upload is in progress. Force-arm (param2 = 21196) overrides all but suction.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING, Callable

from common.messages import Health

if TYPE_CHECKING:  # the vehicle, companion/app.py
    from companion.app import Companion


@dataclass
class Failsafe:
    name: str
    trigger: Callable[[], bool]  # True while the condition holds
    persist: Callable[[], float]  # s the condition must hold before acting
    action: Callable[[], str]  # 'hold' | 'stop' | 'none'
    text: str
    #: its trigger depends on the simulated state (estimate, pressure), so a lockstep companion
    #: holding time still must let time run while it persists (companion/app.py ``idle``);
    #: False for a wall-clock trigger (the ground-station heartbeat)
    on_hardware_time: bool = True
    since: float | None = None
    active: bool = False

    def update(self, now: float) -> str | None:
        """'triggered', 'cleared' or None."""
        if self.trigger():
            if self.since is None:
                self.since = now
            if not self.active and now - self.since >= self.persist():
                self.active = True
                return "triggered"
        else:
            self.since = None
            if self.active:
                self.active = False
                return "cleared"
        return None


class Failsafes:
    def __init__(self, items: list[Failsafe], on_event: Callable[[Failsafe, str], None],
                 vehicle: "Companion | None" = None) -> None:
        self.items = items
        self.vehicle = vehicle
        self.on_event = on_event
        self._n_active = 0  # kept by update(): full_suction() is asked every control period
        self.fired: set[str] = set()  # the names of those that triggered, ever

    def update(self, now: float) -> None:
        for fs in self.items:
            if fs.since is None and not fs.active and not fs.trigger():
                continue  # the common case, every control period: nothing holds, nothing to clear
            ev = fs.update(now)
            if ev:
                self._n_active += 1 if ev == "triggered" else -1
                if ev == "triggered":
                    self.fired.add(fs.name)
                self.on_event(fs, ev)

    @property
    def needs_time(self) -> bool:
        """Simulated time must run: a hardware-time condition persisting toward an action, or
        a full-suction action working (the fan has to bring the pressure up). A HOLD already
        taken, a 'none' action or the wall-clock ground-station trigger do not need it."""
        return any(f.on_hardware_time and f.since is not None and f.action() != "none"
                   and (not f.active or f.action() == "stop") for f in self.items)

    @property
    def active(self) -> list[Failsafe]:
        return [f for f in self.items if f.active]

    def full_suction(self) -> bool:
        return self._n_active > 0 and any(f.active and f.action() == "stop" for f in self.items)

    def arming_refusal(self, force: bool = False) -> str | None:
        """Why the vehicle may not arm now (``prearm_refusal``), or None."""
        return prearm_refusal(self.vehicle, force)


def prearm_refusal(v: Companion, force: bool = False) -> str | None:
    """The pre-arm checks, in order; force-arm skips all but the first (module docstring)."""
    s = v.sample
    dp_min = v.core.model.dp_min(s.estimate.psi_rad)
    if not s.dp_pa >= dp_min:  # NaN refuses too
        return f"suction {s.dp_pa:.0f} Pa below dp_min {dp_min:.0f} Pa (force cannot override)"
    if force:
        return None
    if s.estimate.health == Health.FAILED:  # DEGRADED is usable: it predicts on a late sensor
        return f"estimator not healthy ({s.estimate.health.name})"
    faults = getattr(v.hw, "device_faults", ())
    if faults:
        return f"device not ok: {', '.join(faults)}"
    if _outside_fence(v):  # ArduPilot's fence pre-arm check
        e = s.estimate
        return f"outside the geofence at ({e.x_m:.2f}, {e.y_m:.2f}) m"
    link_check = getattr(v.vehicle, "arm_refusal", None)  # the MAVLink endpoint's; LocalLink has none
    why = link_check() if link_check is not None else None
    if why:
        return why
    if v.vehicle.mission.uploading:
        return "mission upload in progress"
    return None


# --- the failsafes of this robot, declared -------------------------------------------------
def _gcs_lost(v: Companion) -> bool:
    """Armed, the ground station in control was heard, and its heartbeat is older than the
    timeout (wall clock: the link's time, not the hardware's). Another station's heartbeat
    does not count (the endpoint's ``gcs_last_heartbeat``: companion/mavlink/gcs_control.py)."""
    last = v.vehicle.gcs_last_heartbeat
    return v.armed and last is not None and v.wall_clock() - last > v.params.fs_gcs_timeout_s


def _outside_fence(v: Companion) -> bool:
    """The estimate beyond the fence in force by more than fs_fence_margin_m
    (companion/mavlink/fence_protocol.py; an endpoint with no fence store, LocalLink, has no
    fence)."""
    fence = getattr(v.vehicle, "fence", None)
    e = v.sample.estimate
    return fence is not None and fence.breached(e.x_m, e.y_m)


def _fence_breached(v: Companion) -> bool:
    """Armed and outside the fence. HOLD stops the tracks; no action lowers the suction."""
    return v.armed and _outside_fence(v)


@dataclass(frozen=True)
class FailsafeSpec:
    """One row of the table: the trigger reads the vehicle; persistence and action are
    parameters (read at each update, so a parameter change acts at once)."""
    name: str
    text: str
    trigger: Callable[[Companion], bool]
    persist_param: str | None  # parameter holding the persistence (s); None: acts at once
    action_param: str  # parameter holding the action: 'hold' | 'stop' | 'none'
    on_hardware_time: bool = True

    def build(self, v: Companion) -> Failsafe:
        persist = (lambda: 0.0) if self.persist_param is None else (
            lambda: getattr(v.params, self.persist_param))
        return Failsafe(self.name, partial(self.trigger, v), persist,
                        lambda: getattr(v.params, self.action_param), self.text,
                        on_hardware_time=self.on_hardware_time)


FAILSAFES: tuple[FailsafeSpec, ...] = (
    FailsafeSpec("gcs", "ground station heartbeat lost", _gcs_lost, None, "fs_gcs_action",
                 on_hardware_time=False),
    FailsafeSpec("ekf", "estimator unhealthy", lambda v: v.sample.estimate.health == Health.FAILED,
                 "fs_persist_s", "fs_ekf_action"),
    FailsafeSpec("suction", "suction below dp_min", lambda v: v.sample.dp_pa < v.dp_min_pa,
                 "fs_dp_persist_s", "fs_dp_action"),
    FailsafeSpec("fence", "beyond the geofence", _fence_breached, "fs_fence_persist_s", "fs_fence_action"),
    # a robot's device silent (fs_dev_silent_s already waited), faulted or gone (companion/device_health.py)
    FailsafeSpec("device", "a device is silent or faulted", lambda v: bool(getattr(v.hw, "device_faults", ())),
                 None, "fs_dev_action"),
)


def build_failsafes(v: Companion, on_event: Callable[[Failsafe, str], None],
                    table: tuple[FailsafeSpec, ...] = FAILSAFES) -> Failsafes:
    return Failsafes([spec.build(v) for spec in table], on_event, v)
