"""The vehicle: arming, modes, missions and failsafes around the control core, at a fixed
rate on a Hardware object (companion/hardware.py), behind an endpoint toward ground
stations (companion/link.py). ``companion`` (companion/cli.py) runs it aboard; ``sitl run``
(sitl/runner.py) runs the same class on the simulated world with no link.

One period (``tick``): read the hardware, run the failsafes (companion/failsafe.py), let the
mode (companion/modes.py) give the path sample, step the control core (companion/core.py),
write, log, step the hardware. The suction controller runs in every mode, armed or not: the
fan is never stopped on a wall. ``safe_state`` (leaving the loop, SIGINT/SIGTERM) stops the
tracks, fan at the holding set-point. Time: the hardware's for the loop, the wall's for the link.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

from companion import modes
from companion.core import ControlCore, TickRecord
from companion.failsafe import Failsafe, build_failsafes
from companion.guided import GuidedDriving
from companion.hardware import Hardware, HardwareSample
from companion.link import EndpointFactory, LocalLink, mavlink_endpoint
from companion.logchannels import CompanionLog, open_log
from companion.manual import ManualInput
from companion.mavlink import modes as mode_ids
from companion.mavlink.log_files import log_files_for
from companion.mavlink.mission_protocol import STATE_ACTIVE, STATE_COMPLETE, STATE_NOT_STARTED, STATE_PAUSED
from companion.mavlink.params_protocol import ParamStore, param_id_of
from companion.mavlink.telemetry import VehicleSnapshot
from companion.scheduler import Scheduler
from common.messages import Health, TrackCommand
from companion.params import Params
from estimator.params import waiting_for_restart
from mission.items import MissionError, MissionItem, MissionPlan, has_home
from mission.reference import Pose, ReferenceTrajectory

FAILED = Health.FAILED  # read every control period: a module constant, not an enum lookup

class Companion(GuidedDriving):
    """The vehicle (the endpoint's VehicleCore: companion/mavlink/vehicle.py; go-to and sticks: companion/guided.py)."""

    def __init__(self, store: ParamStore, hw: Hardware, link: str | EndpointFactory | None = None, *,
                 wall_clock: Callable[[], float] = time.monotonic, speedup: int = 1,
                 log: Callable[[str, str], None] | None = None, mcap=None, log_dir: str | Path | None = None) -> None:
        self.store, self.hw, self.wall_clock = store, hw, wall_clock
        if isinstance(mcap, (str, Path)):
            mcap = open_log(Path(mcap), hw.now(), store.params)
        p = store.params
        self.log = CompanionLog(mcap, p.ctrl_rate_hz, p.log_rate_hz) if mcap is not None else None
        self.log_files = log_files_for(mcap, log_dir)  # offered to ground stations (LOG_* messages)
        self.speedup = max(1, int(speedup)) if hw.lockstep else 1
        self.hold_time_while_idle = self.speedup > 1  # companion/scheduler.py says why
        self.events: list[tuple[float, str, str]] = []
        self._log_cb = log
        self.armed, self._mode = False, modes.HOLD  # _mode: a modes.Mode
        self.items: list[MissionItem] = []
        self.fixed_plan: MissionPlan | None = None
        self.plan: MissionPlan | None = None
        self.reported: set[int] = set()
        self.manual = ManualInput()  # MANUAL's last stick input (companion/manual.py)
        self.snap = VehicleSnapshot()
        self._snap_of: tuple = ()  # (sample, set-point, command, fan): snapshot() fills from it
        self.dp_min_pa = 0.0  # dp_min at the estimated heading, this period
        self._dt_s = 1.0 / p.ctrl_rate_hz
        self.record: TickRecord | None = None  # the last control period's
        self._health = Health.OK
        self.core = self._build_core(p)
        self.sample: HardwareSample = hw.read()
        e = self.sample.estimate
        self.home = Pose(e.x_m, e.y_m, e.psi_rad)
        factory = LocalLink if link is None else mavlink_endpoint(link) if isinstance(link, str) else link
        self.vehicle = factory(self, store, clock=wall_clock, log=self._log, on_command=self._command_logged)
        if self.log is not None:  # a full disk stops the log, not the robot: say so
            self.log.on_stop = lambda text: self._say(2, text)
        self.failsafes = build_failsafes(self, self._failsafe_event)
        getattr(hw, "report_devices_to", lambda *_: None)(self._say)  # a robot's (device_health.py)
        self.core.suction.grip.say = lambda text: (self._log("warning", text), self._say(4, text))  # carried
        self.defer_preparation = False  # the real-time loop builds tables in its idle time (scheduler)
        self.tick_wall: list[float] = []  # wall time of each loop iteration start (bench)
        self._stop = False
        self.refresh_idle()  # telemetry from the first sample, before any tick
        self._log_mode("start")

    # --- plumbing ---------------------------------------------------------------------------
    @property
    def params(self) -> Params:
        return self.store.params

    @property
    def mode(self) -> mode_ids.Mode:
        """The mode's MAVLink identity (the endpoint's heartbeat and commands use it)."""
        return self._mode.ident

    @property
    def mission(self):
        return self.vehicle.mission

    def _build_core(self, p: Params) -> ControlCore:
        return ControlCore.on(p, self.hw, getattr(self, "core", None))  # a PARAM_SET: carry the old core

    def _log(self, severity: str, text: str) -> None:
        t = self.hw.now()
        self.events.append((t, severity, text))
        if self.log is not None:
            self.log.event(t, text, severity)
        if self._log_cb:
            self._log_cb(severity, text)

    def _log_mode(self, reason: str) -> None:
        if self.log is not None:
            ms = self.vehicle.mission
            self.log.mode(self.hw.now(), self.mode.name, self.armed, ms.current, ms.state, self.failsafe_active, reason)

    def _command_logged(self, m, cmd: int, params, result: int, why: str | None) -> None:
        if self.log is not None:
            self.log.command(self.hw.now(), cmd, params, (m.get_srcSystem(), m.get_srcComponent()), result, why)

    def _say(self, severity: int, text: str) -> None:
        self.vehicle.statustext(severity, text)

    def _changed(self, what: str) -> None:
        self._log("info", what)
        self._log_mode(what)
        self.vehicle.heartbeat()

    @property
    def idle(self) -> bool:
        """Nothing moves: not driving a plan or fresh sticks (Mode.moving), and no failsafe
        needing time (Failsafes.needs_time: a condition on the simulated state persisting
        toward its action, or full suction working)."""
        return not (self.armed and self._mode.moving(self)) and not self.failsafes.needs_time

    @property
    def failsafe_active(self) -> bool:
        return any(f.active and f.action() != "none" for f in self.failsafes.items)

    # --- what the modes read ----------------------------------------------------------------
    def has_mission(self) -> bool:
        return self.fixed_plan is not None or len(self.items) > (1 if self.home_item else 0)

    @property
    def home_item(self) -> bool:
        return has_home(self.items, self.vehicle.home_item)

    def pose(self) -> Pose:
        e = self.sample.estimate
        return Pose(e.x_m, e.y_m, e.psi_rad)

    def mission_state(self) -> int:
        return self.vehicle.mission.state

    # --- switching ----------------------------------------------------------------------------
    def switch_to(self, mode: modes.Mode, say: str | None = None, why: str = "") -> None:
        """Leave the current mode for ``mode`` without asking it (a mode's end, a failsafe);
        ``say`` goes to the ground station, ``why`` to the log."""
        self._mode.exit(self)
        self._mode = mode
        if say:
            self._say(6, say)
        self._changed(f"mode {mode.ident.name}{f' ({why})' if why else ''}")

    def start_driving(self) -> str | None:
        """Build the current (driving) mode's plan from here and now."""
        t = self.hw.now()
        try:
            self.plan = self._mode.start(self, t)
        except MissionError as e:
            self.plan = None
            return f"cannot drive the mission: {e}"
        if self.plan is None:
            return None  # GUIDED with no go-to yet: the tracks stay stopped
        # no table build inside the control loop (in its idle time: companion/sideslip_tables.py)
        self.core.prepare(self.plan.trajectory, defer=self.defer_preparation)
        self._say(6, f"{self._mode.ident.name}: driving from item {self.plan.first}, "
                     f"{self.plan.trajectory.duration_s:.1f} s")
        return None

    def stop_driving(self) -> None:
        self.plan = None

    # --- VehicleCore: what the endpoint asks --------------------------------------------------
    def arm(self, on: bool, force: bool) -> str | None:
        if not on:
            if self.armed:
                self.armed = False
                if self.mission_state() == STATE_ACTIVE:
                    self.vehicle.mission.state = STATE_PAUSED
                self._changed("disarmed")
            return None
        if self.armed:
            return None
        why = self._arm_checks(force)
        if why:
            return f"arming refused: {why}"
        self.armed = True
        self.home = self.pose()  # home is where the robot was armed (ArduPilot's), RTL's goal
        self._changed("armed")
        if self._mode.drives:
            why = self.start_driving()
            if why:
                self._mode = modes.HOLD
                self._say(4, f"{why}: HOLD")
                self.vehicle.heartbeat()
        return None

    def _arm_checks(self, force: bool = False) -> str | None:
        """ArduPilot-like pre-arm checks (companion/failsafe.py prearm_refusal): force-arm
        overrides all but suction."""
        return self.failsafes.arming_refusal(force)

    def set_mode(self, ident: mode_ids.Mode) -> str | None:
        mode = modes.BY_IDENT[ident]
        if mode is self._mode:
            if mode.drives and self.armed and self.plan is None:
                return self.start_driving()
            return None
        why = mode.enter(self)
        if why:
            return why
        old = self._mode
        old.exit(self)
        self._mode = mode
        if mode.drives and self.armed:
            why = self.start_driving()
            if why:
                self._mode = old
                return why
        self._changed(f"mode {mode.ident.name}")
        return None

    def mission_start(self, first: int | None) -> str | None:
        if not self.has_mission():
            return "mission start refused: no mission stored"
        if not self.armed:
            return "mission start refused: not armed"
        if first is None and self._mode is modes.AUTO and self.plan is not None:
            return None  # already driving (MAVSDK sets AUTO, then sends MISSION_START)
        if first is not None:
            why = self.set_current(first)
            if why:
                return why
        elif self.mission_state() == STATE_COMPLETE:
            self.set_current(1 if self.home_item else 0)
        self._mode.exit(self)
        self._mode = modes.AUTO
        why = self.start_driving()
        if why:
            self._mode = modes.HOLD
            return why
        self._changed("mode AUTO (mission start)")
        return None

    def set_current(self, seq: int) -> str | None:
        lo = 1 if self.home_item else 0
        if not lo <= seq < len(self.items):
            return f"item {seq} is not in the mission ({lo}..{len(self.items) - 1})"
        ms = self.vehicle.mission
        ms.current = seq
        if self.plan is not None and self._mode is modes.AUTO:
            self.stop_driving()
            return self.start_driving()
        if ms.state == STATE_COMPLETE:
            ms.state = STATE_NOT_STARTED
        return None

    def mission_stored(self, items: list[MissionItem]) -> None:
        self.items = items
        self.fixed_plan = None
        self.reported.clear()
        self.plan = None
        if self.defer_preparation:  # its circles' tables, from now on
            from companion.sideslip_tables import builder_of, circle_twists
            builder_of(self.core.drivable).enqueue_twists(circle_twists(items, self.params, self.home_item))
        if self.log is not None:
            self.log.mission(self.hw.now(), items)

    def fly_trajectory(self, trajectory: ReferenceTrajectory) -> str | None:
        """Arm and fly a reference given whole (``sitl run``'s scenario) in AUTO, as a mission
        would be: the same arming checks, modes and failsafes. None, or why not."""
        self.fixed_plan = MissionPlan(trajectory)
        self.items, self.reported = [], set()
        why = self.arm(True, force=False)
        return why or self.set_mode(mode_ids.AUTO)

    def upload_refusal(self) -> str | None:
        if self.armed and self._mode.moving(self):
            return f"vehicle is driving in {self.mode.name}"
        return None

    def params_changed(self, params: Params) -> None:
        self.core = self._build_core(params)
        self._dt_s = 1.0 / params.ctrl_rate_hz
        if self.plan is not None:
            self.core.prepare(self.plan.trajectory, defer=self.defer_preparation)
        if self.log is not None:
            self.log.set_rate(params.ctrl_rate_hz, params.log_rate_hz)
        self._log("info", "parameters changed: controllers rebuilt")
        # The estimator lives in the hardware (companion/hw_hil.py, hw_robot.py) and is built
        # once, with derived constants: say so rather than acknowledge a change that waits.
        stale = waiting_for_restart(getattr(getattr(self.hw, "estimator", None), "p", None), params)
        if stale:
            more = f" (+{len(stale) - 1})" if len(stale) > 1 else ""  # STATUSTEXT: 50 chars
            self._say(4, f"{param_id_of(stale[0])}{more}: takes effect at restart")

    def snapshot(self) -> VehicleSnapshot:
        """What telemetry reports, filled when asked (a few times a second, not every tick)."""
        self.snap.take(*self._snap_of)
        self.snap.dp_min_pa = self.dp_min_pa
        return self.snap

    def _failsafe_event(self, fs: Failsafe, ev: str) -> None:
        action = fs.action()
        if ev == "triggered":
            self._say(2, f"failsafe {fs.name}: {fs.text}, action {action}")
            if action in ("hold", "stop") and self._mode is not modes.HOLD:
                self.switch_to(modes.HOLD, why="failsafe")
            else:
                self._log_mode(f"failsafe {fs.name}")
        else:
            self._say(5, f"failsafe {fs.name} cleared")
            self._log_mode(f"failsafe {fs.name} cleared")
            self.vehicle.heartbeat()

    # --- the control period -----------------------------------------------------------------
    def tick(self) -> TickRecord:
        """One control period on hardware time."""
        hw = self.hw
        s = self.sample = hw.read()
        t, est = s.t_s, s.estimate
        if est.health != self._health:
            self._health_changed(est.health)
        self.dp_min_pa = self.core.model.dp_min(est.psi_rad)
        self.failsafes.update(t)
        path = self._mode.update(self, t) if self.armed else None
        if est.health == FAILED:
            path = None
        r = self.record = self.core.step(t, est, s.dp_pa, path, self.failsafes.full_suction())
        hw.write(r.command, r.fan_rpm)
        self._snap_of = (s, r.fan.setpoint_pa, r.command, r.fan_rpm)
        if self.log is not None:
            if self.log.due():
                self.log.tick(r)
            if self.vehicle.mission.current != self.log.mode_item:
                self._log_mode("mission item")
        hw.step(self._dt_s)
        return r

    def _health_changed(self, health: Health) -> None:
        self._health = health
        est = getattr(self.hw, "estimator", None)  # the estimator aboard says why, when there is one
        why = ", ".join(est.health()[1]) if est is not None else ""
        self._log("warning" if health else "info", f"estimator {health.name} ({why or 'all sensors fresh'})")

    def refresh_idle(self) -> None:
        """While simulated time stands still: read the hardware without stepping it (no new
        observation: the same sample), keep the telemetry true and run the failsafes (the
        ground-station one runs on the wall clock; any condition that holds makes time run
        again, see ``idle``). Nothing stateful is advanced, so the run stays repeatable."""
        s = self.sample = self.hw.read()
        psi = s.estimate.psi_rad
        self.dp_min_pa = self.core.model.dp_min(psi)
        self.failsafes.update(s.t_s)
        sp, _ = self.core.suction.setpoint(psi)
        if self.record is not None:
            cmd, fan = self.record.command, self.record.fan_rpm
        else:  # before the first tick the fan holds what the hardware started with: show the hold
            cmd, fan = TrackCommand(s.t_s, 0.0, 0.0), self.core.suction.initial_fan_rpm(sp)
        self._snap_of = (s, sp, cmd, fan)

    def safe_state(self) -> None:
        """Tracks stopped, fan holding (or what it holds now, if more): written before a read that may fail."""
        s, fan_now = self.sample, self.record.fan_rpm if self.record is not None else 0.0
        self.hw.write(TrackCommand(s.t_s, 0.0, 0.0), self.core.hold_fan(s.estimate.psi_rad, fan_now))
        self.sample = self.hw.read()
        self.armed = False
        self.plan = None
        self._mode = modes.HOLD
        self._log_mode("companion stopping")
        try:
            self._say(5, "companion stopping: tracks stopped, suction held")
            self.vehicle.heartbeat()
        except Exception:
            pass

    # --- the process ---------------------------------------------------------------------------
    def stop(self) -> None:
        self._stop = True

    def run(self, duration_s: float | None = None, *, record_ticks: bool = False) -> None:
        """The fixed-rate loop (companion/scheduler.py) until stop() or duration_s of wall
        time, then the safe state."""
        Scheduler(self, record_ticks=record_ticks).run(duration_s)

    def close(self) -> None:
        self.vehicle.close()
        getattr(self.hw, "close", lambda: None)()  # e.g. tells a SITL process to stop now
        if self.log is not None:
            self.log.close(self.hw.now())
