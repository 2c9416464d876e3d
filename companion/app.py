"""The companion process: a fixed-rate loop of estimator read, controllers, failsafes and
the MAVLink vehicle endpoint, against a Hardware object (companion/hardware.py).

    companion [--config FILE] [--set name=value ...] [--link URL] [--param-file PATH]
              [--hardware MODULE:FACTORY] [--speedup N] [--duration S] [--log PATH|off]

Modes (companion/mavlink/modes.py): in MANUAL, HOLD and GUIDED the tracks are stopped; in
AUTO the FLCT (or PID) tracks the mission's reference (mission/items.py), in RTL a
straight return to the position the companion started at. The suction controller runs in
every mode, armed or not: the fan is never stopped on a wall. SIGINT/SIGTERM end the loop
and leave the robot in the safe state: tracks stopped, fan at the holding set-point.

Log: the companion's own view goes to an MCAP file (companion/mcaplog.py): /estimate,
/reference, /errors, /commands, /pressure at log_rate_hz and the pose (foxglove
FrameTransform/PoseInFrame), /mode (mode, armed, mission item) on every change, /events
(foxglove.Log: every STATUSTEXT, mode change, failsafe), /mavlink/commands (each command
received and its result) and /mavlink/mission (each mission stored). log_time is hardware
time plus an epoch: the UTC wall clock at hardware time 0 (metadata ``companion_clock``), so
the log reads in real time aboard. fsync every 2 s (field notes section 2). ``--log off``
disables it; by default logs/companion-<UTC time>.mcap.

Time: the control loop runs on hardware time (``Hardware.now``); the link (heartbeat,
telemetry rates, protocol timeouts, GCS failsafe) on the monotonic wall clock. With a
lockstep (simulated) hardware, ``--speedup N`` runs N control ticks per wall period, and with
N > 1 simulated time stands still while the vehicle is idle (not driving a plan, no failsafe
on the simulated state persisting or pulling full suction): a ground station's round trips take wall time, and at 50 ticks a period that wall
time would become a machine-dependent stretch of simulated time before the mission starts and
after it ends. So a mission flown faster than real time starts at the same simulated instant
whatever the ground station's timing, and the same seed gives the same log. At N = 1 (a
robot's time) time always runs.
"""

from __future__ import annotations

import argparse
import importlib
import math
import signal
import sys
import time
import tomllib
from pathlib import Path
from typing import Callable

from companion.failsafe import Failsafe, Failsafes
from companion.hardware import Hardware
from companion.mavlink import modes
from companion.mavlink.mission_protocol import (STATE_ACTIVE, STATE_COMPLETE, STATE_NO_MISSION,
                                                STATE_NOT_STARTED, STATE_PAUSED)
from companion.mavlink.params_protocol import ParamStore, param_id_of
from companion.mavlink.telemetry import VehicleSnapshot
from companion.mavlink.vehicle import MavlinkVehicle
from companion.mcaplog import McapLog
from pymavlink.dialects.v20 import common as _ml  # after companion.mavlink.vehicle: MAVLink 2
from companion.messages import Health, TrackCommand
from companion.model import RobotModel
from companion.params import ESTIMATOR_SPECS, Params
from companion.suction import SuctionController
from companion.trajectory import DrivableReference, make_controller
from mission.items import MissionError, MissionItem, MissionPlan, build_plan, has_home, waypoint_wall
from mission.reference import Pose

DEFAULT_LINK = "udpout:127.0.0.1:14550"
DEFAULT_HARDWARE = "sitl.companion_sim:make_hardware"
# Series of the companion's log: the names the SITL runner uses, so `sitl review` reads both.
EST_FIELDS = ("x_m", "y_m", "psi_rad", "v_mps", "psi_dot_rps", "vy_mps", "health", "pos_sigma_m", "psi_sigma_rad")
REF_FIELDS = ("x_m", "y_m", "psi_rad", "v_mps", "psi_dot_rps")
ERR_FIELDS = ("ex_m", "ey_m", "epsi_rad", "ky", "kpsi", "kp")
CMD_FIELDS = ("omega1_cmd_rps", "omega2_cmd_rps", "force1_n", "force2_n", "saturated", "fan_cmd_rpm")
PRESSURE_FIELDS = ("dp_pa", "setpoint_pa", "dp_min_pa", "margin_pa")
MODE_SCHEMA = {"type": "object", "title": "wallclimb.Mode", "properties": {
    "t_s": {"type": "number"}, "mode": {"type": "string"}, "armed": {"type": "boolean"},
    "mission_current": {"type": "integer"}, "mission_state": {"type": "integer"},
    "failsafe": {"type": "boolean"}, "reason": {"type": "string"}}}
COMMAND_SCHEMA = {"type": "object", "title": "wallclimb.MavlinkCommand", "properties": {
    "t_s": {"type": "number"}, "command": {"type": "integer"}, "name": {"type": "string"},
    "params": {"type": "array", "items": {"type": ["number", "null"]}},
    "source": {"type": "array", "items": {"type": "integer"}},
    "result": {"type": "integer"}, "result_name": {"type": "string"}, "reason": {"type": "string"}}}
MISSION_SCHEMA = {"type": "object", "title": "wallclimb.MissionStored", "properties": {
    "t_s": {"type": "number"}, "count": {"type": "integer"},
    "items": {"type": "array", "items": {"type": "object"}}}}
RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED"}


def open_log(path: Path, hw: Hardware, params: Params, extra: dict | None = None) -> McapLog:
    """The companion's MCAP log; log_time = hardware time + the UTC time of hardware time 0."""
    epoch_ns = time.time_ns() - round(hw.now() * 1e9)
    log = McapLog(path, profile="wallclimb-companion", epoch_ns=epoch_ns, fsync_period_s=2.0,
                  sigterm=False)
    log.metadata("companion_clock", {"time_base": "hardware (Hardware.now, monotonic)",
                                     "epoch_ns": str(epoch_ns),
                                     "epoch_is": "UTC wall clock when hardware time was 0"})
    log.metadata("params", {k: str(v) for k, v in params.as_dict().items()})
    if extra:
        log.metadata("companion", {k: str(v) for k, v in extra.items()})
    log.channel("/estimate", EST_FIELDS)
    log.channel("/reference", REF_FIELDS)
    log.channel("/errors", ERR_FIELDS)
    log.channel("/commands", CMD_FIELDS)
    log.channel("/pressure", PRESSURE_FIELDS)
    log.json_channel("/mode", MODE_SCHEMA)
    log.json_channel("/mavlink/commands", COMMAND_SCHEMA)
    log.json_channel("/mavlink/mission", MISSION_SCHEMA)
    return log


class Companion:
    """The vehicle: modes, arming, mission execution, failsafes (implements VehicleCore)."""

    def __init__(self, store: ParamStore, hw: Hardware, link: str, *,
                 wall_clock: Callable[[], float] = time.monotonic, speedup: int = 1,
                 log: Callable[[str, str], None] | None = None,
                 mcap: McapLog | str | Path | None = None) -> None:
        self.store, self.hw, self.wall_clock = store, hw, wall_clock
        if isinstance(mcap, (str, Path)):
            mcap = open_log(Path(mcap), hw, store.params)
        self.mcap = mcap
        self._log_every = 1
        self._tick_n = 0
        self._last_err = None
        self.speedup = max(1, int(speedup)) if hw.lockstep else 1
        self.hold_time_while_idle = self.speedup > 1  # the module docstring says why
        self._keepalive_at = 0.0
        self.events: list[tuple[float, str, str]] = []
        self._log_cb = log
        self.armed = False
        self.mode = modes.HOLD
        self.items: list[MissionItem] = []
        self.plan: MissionPlan | None = None
        self._reported: set[int] = set()
        self._snap = VehicleSnapshot()
        self._last_cmd = TrackCommand(0.0, 0.0, 0.0)
        self._last_fan = 0.0
        self._build_controllers(store.params)
        s0 = hw.read()
        self.home = Pose(s0.estimate.x_m, s0.estimate.y_m, s0.estimate.psi_rad)
        self._sample = s0
        self.vehicle = MavlinkVehicle(self, store, link, clock=wall_clock, log=self._log,
                                      on_command=self._command_logged)
        p = lambda: self.store.params  # noqa: E731
        v = self.vehicle
        self.failsafes = Failsafes([
            Failsafe("gcs", lambda: self.armed and v.gcs_last_heartbeat is not None
                     and self.wall_clock() - v.gcs_last_heartbeat > p().fs_gcs_timeout_s,
                     lambda: 0.0, lambda: p().fs_gcs_action, "ground station heartbeat lost",
                     on_hardware_time=False),
            Failsafe("ekf", lambda: self._sample.estimate.health == Health.FAILED,
                     lambda: p().fs_persist_s, lambda: p().fs_ekf_action, "estimator unhealthy"),
            Failsafe("suction", lambda: self._sample.dp_pa < self._snap.dp_min_pa,
                     lambda: p().fs_dp_persist_s, lambda: p().fs_dp_action, "suction below dp_min"),
        ], self._failsafe_event)
        self.tick_wall: list[float] = []  # wall time of each loop iteration start (bench)
        self._stop = False
        self._mode_logged = None
        self._set_log_rate(store.params)
        self._ticked = False
        self.refresh_idle()  # telemetry from the first sample, before any tick
        self._log_mode("start")

    # --- plumbing ---------------------------------------------------------------------------
    @property
    def params(self) -> Params:
        return self.store.params

    def _build_controllers(self, p: Params) -> None:
        self.model = RobotModel(p)
        self.ctrl = make_controller(p, self.model)
        self.suction = SuctionController(p, self.model)
        self.drivable = DrivableReference(self.model)

    def _log(self, severity: str, text: str) -> None:
        t = self.hw.now()
        self.events.append((t, severity, text))
        if self.mcap is not None:
            self.mcap.event(t, text, severity if severity in ("debug", "info", "warning", "error") else "info",
                            "companion")
        if self._log_cb:
            self._log_cb(severity, text)

    # --- the MCAP log ---------------------------------------------------------------------
    def _set_log_rate(self, p: Params) -> None:
        self._log_every = max(1, int(round(p.ctrl_rate_hz / p.log_rate_hz)))

    def _log_mode(self, reason: str) -> None:
        if self.mcap is None:
            return
        ms = self.vehicle.mission
        key = (self.mode.name, self.armed, ms.current, ms.state, self.failsafe_active)
        if key == self._mode_logged:
            return
        self._mode_logged = key
        self.mcap.write_json("/mode", self.hw.now(), {
            "t_s": self.hw.now(), "mode": self.mode.name, "armed": self.armed,
            "mission_current": ms.current, "mission_state": ms.state,
            "failsafe": self.failsafe_active, "reason": reason})

    def _command_logged(self, m, cmd: int, params, result: int, why: str | None) -> None:
        if self.mcap is None:
            return
        entry = _ml.enums["MAV_CMD"].get(cmd)
        name = entry.name if entry is not None else f"MAV_CMD {cmd}"
        t = self.hw.now()
        self.mcap.write_json("/mavlink/commands", t, {
            "t_s": t, "command": cmd, "name": name,
            "params": [None if not isinstance(v, (int, float)) or not math.isfinite(v) else float(v) for v in params],
            "source": [m.get_srcSystem(), m.get_srcComponent()], "result": result,
            "result_name": RESULT_NAMES.get(result, str(result)), "reason": why or ""})
        self.mcap.event(t, f"command {name}: {RESULT_NAMES.get(result, result)}" + (f" ({why})" if why else ""),
                        "info" if result == 0 else "warning", "mavlink")

    def _say(self, severity: int, text: str) -> None:
        self.vehicle.statustext(severity, text)

    @property
    def idle(self) -> bool:
        """Nothing moves: not driving a plan, and no failsafe needing time (Failsafes.needs_time:
        a condition on the simulated state persisting toward its action, or full suction
        working)."""
        return not (self.armed and self.mode.drives and self.plan is not None) and not self.failsafes.needs_time

    @property
    def failsafe_active(self) -> bool:
        return any(f.active and f.action() != "none" for f in self.failsafes.items)

    # --- VehicleCore --------------------------------------------------------------------------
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
        if not force:
            why = self._arm_checks()
            if why:
                return f"arming refused: {why}"
        self.armed = True
        self._changed("armed")
        if self.mode.drives:
            why = self._start_driving()
            if why:
                self.mode = modes.HOLD
                self._say(4, f"{why}: HOLD")
                self.vehicle.heartbeat()
        return None

    def _arm_checks(self) -> str | None:
        s = self._sample
        if s.estimate.health == Health.FAILED:
            return "estimator unhealthy"
        if s.dp_pa < self.model.dp_min(s.estimate.psi_rad):
            return f"suction {s.dp_pa:.0f} Pa below dp_min {self.model.dp_min(s.estimate.psi_rad):.0f} Pa"
        if self.vehicle.mission.uploading:
            return "mission upload in progress"
        return None

    def set_mode(self, mode: modes.Mode) -> str | None:
        if mode is self.mode:
            if mode.drives and self.armed and self.plan is None:
                return self._start_driving()
            return None
        if mode is modes.AUTO and not self._drivable_items():
            return "AUTO refused: no mission stored"
        old = self.mode
        self.mode = mode
        if mode.drives and self.armed:
            why = self._start_driving()
            if why:
                self.mode = old
                return why
        elif not mode.drives:
            self._stop_driving()
        self._changed(f"mode {mode.name}")
        return None

    def mission_start(self, first: int | None) -> str | None:
        if not self._drivable_items():
            return "mission start refused: no mission stored"
        if not self.armed:
            return "mission start refused: not armed"
        if first is None and self.mode is modes.AUTO and self.plan is not None:
            return None  # already driving (MAVSDK sets AUTO, then sends MISSION_START)
        if first is not None:
            why = self.set_current(first)
            if why:
                return why
        elif self.mission_state() == STATE_COMPLETE:
            self.set_current(1 if self._home else 0)
        self._stop_driving()
        self.mode = modes.AUTO
        why = self._start_driving()
        if why:
            self.mode = modes.HOLD
            return why
        self._changed("mode AUTO (mission start)")
        return None

    def set_current(self, seq: int) -> str | None:
        lo = 1 if self._home else 0
        if not lo <= seq < len(self.items):
            return f"item {seq} is not in the mission ({lo}..{len(self.items) - 1})"
        ms = self.vehicle.mission
        ms.current = seq
        if self.plan is not None and self.mode is modes.AUTO:
            self._stop_driving()
            return self._start_driving()
        if ms.state == STATE_COMPLETE:
            ms.state = STATE_NOT_STARTED
        return None

    def mission_stored(self, items: list[MissionItem]) -> None:
        self.items = items
        self._reported.clear()
        self.plan = None
        if self.mcap is not None:
            t = self.hw.now()
            self.mcap.write_json("/mavlink/mission", t, {"t_s": t, "count": len(items), "items": [
                {"seq": it.seq, "frame": it.frame, "command": it.command,
                 "params": [None if math.isnan(v) else v for v in (it.param1, it.param2, it.param3, it.param4)],
                 "x": it.x, "y": it.y} for it in items]})

    def upload_refusal(self) -> str | None:
        if self.armed and self.mode.drives:
            return f"vehicle is driving in {self.mode.name}"
        return None

    def params_changed(self, params: Params) -> None:
        self._build_controllers(params)
        self._set_log_rate(params)
        self._log("info", "parameters changed: controllers rebuilt")
        # The estimator lives in the hardware (companion/hw_hil.py, hw_robot.py) and is built
        # once, with derived constants: say so rather than acknowledge a change that waits.
        running = getattr(getattr(self.hw, "estimator", None), "p", None)  # what it was built with
        stale = [s.name for s in ESTIMATOR_SPECS
                 if running is not None and getattr(running, s.name) != getattr(params, s.name)]
        if stale:
            more = f" (+{len(stale) - 1})" if len(stale) > 1 else ""  # STATUSTEXT: 50 chars
            self._say(4, f"{param_id_of(stale[0])}{more}: takes effect at restart")

    def snapshot(self) -> VehicleSnapshot:
        return self._snap

    # --- missions ---------------------------------------------------------------------------
    def _drivable_items(self) -> bool:
        return len(self.items) > (1 if self._home else 0)

    @property
    def _home(self) -> bool:
        return has_home(self.items, self.vehicle.home_item)

    def mission_state(self) -> int:
        return self.vehicle.mission.state

    def _pose(self) -> Pose:
        e = self._sample.estimate
        return Pose(e.x_m, e.y_m, e.psi_rad)

    def _start_driving(self) -> str | None:
        ms = self.vehicle.mission
        t = self.hw.now()
        try:
            if self.mode is modes.RTL:
                self.plan = build_plan([waypoint_wall(0, self.home.x_m, self.home.y_m, self.params)],
                                       self._pose(), self.params, home_item=False, t_start_s=t)
            else:
                if not self._drivable_items():
                    return "no mission stored"
                self.plan = build_plan(self.items, self._pose(), self.params,
                                       home_item=self._home, first=ms.current, t_start_s=t)
                ms.current = self.plan.first
                ms.state = STATE_ACTIVE
                self._reported = {s for s in self._reported if s < self.plan.first}
                ms.send_current()
        except MissionError as e:
            self.plan = None
            return f"cannot drive the mission: {e}"
        self.ctrl.reset()
        self.drivable.prepare(self.plan.trajectory)  # no table build inside the control loop
        self._say(6, f"{self.mode.name}: driving from item {self.plan.first}, "
                     f"{self.plan.trajectory.duration_s:.1f} s")
        return None

    def _stop_driving(self) -> None:
        self.plan = None
        ms = self.vehicle.mission
        if ms.state == STATE_ACTIVE:
            ms.state = STATE_PAUSED

    def _progress(self, t: float) -> None:
        plan, ms = self.plan, self.vehicle.mission
        if plan is None:
            return
        if self.mode is modes.AUTO:
            for seq in sorted(plan.item_end_s):
                if seq in self._reported or t < plan.item_end_s[seq]:
                    continue
                self._reported.add(seq)
                ms.send_reached(seq)
                if seq + 1 < len(self.items):
                    ms.current = seq + 1
                ms.send_current()
        if t >= plan.trajectory.t_end_s + 0.5:
            what = "mission complete" if self.mode is modes.AUTO else "returned"
            if self.mode is modes.AUTO:
                ms.state = STATE_COMPLETE
                ms.current = plan.last
                ms.send_current()
            self.plan = None
            self.mode = modes.HOLD
            self._say(6, f"{what}: HOLD")
            self._changed("mode HOLD")

    def _changed(self, what: str) -> None:
        self._log("info", what)
        self._log_mode(what)
        self.vehicle.heartbeat()

    def _failsafe_event(self, fs: Failsafe, ev: str) -> None:
        action = fs.action()
        if ev == "triggered":
            self._say(2, f"failsafe {fs.name}: {fs.text}, action {action}")
            if action in ("hold", "stop") and self.mode is not modes.HOLD:
                self._stop_driving()
                self.mode = modes.HOLD
                self._changed("mode HOLD (failsafe)")
            else:
                self._log_mode(f"failsafe {fs.name}")
        else:
            self._say(5, f"failsafe {fs.name} cleared")
            self._log_mode(f"failsafe {fs.name} cleared")
            self.vehicle.heartbeat()

    # --- the loop ---------------------------------------------------------------------------
    def tick(self) -> None:
        """One control period on hardware time."""
        p, hw = self.params, self.hw
        s = hw.read()
        self._sample = s
        t, est = s.t_s, s.estimate
        dp_min = self.model.dp_min(est.psi_rad)
        self._snap.dp_min_pa = dp_min
        self.failsafes.update(t)
        self._progress(t)
        cmd = None
        accel = 0.0
        ref = err = None
        if self.armed and self.mode.drives and self.plan is not None and est.health != Health.FAILED:
            ref = self.drivable(self.plan.trajectory.at(t), est)
            cmd, err = self.ctrl.update(est, ref, s.dp_pa)
            accel = self.ctrl.last_accel_demand
        if cmd is None:
            cmd = TrackCommand(t, 0.0, 0.0)
        fan = self.suction.update(t, est.psi_rad, s.dp_pa, cmd, accel, est.v_mps,
                                  ref is not None and ref.psi_dot_rps != 0.0)
        fan_rpm = p.fan_max_rpm if self.failsafes.full_suction() else fan.fan_rpm
        hw.write(cmd, fan_rpm)
        self._last_cmd, self._last_fan = cmd, fan_rpm
        self._ticked = True
        self._fill_snapshot(s, fan.setpoint_pa, cmd, fan_rpm)
        if self.mcap is not None:
            self._tick_n += 1
            if self._tick_n >= self._log_every:
                self._tick_n = 0
                self._write_log(t, est, ref, err, cmd, fan, fan_rpm, s.dp_pa, dp_min)
            if self.vehicle.mission.current != (self._mode_logged or (0, 0, -1))[2]:
                self._log_mode("mission item")
        hw.step(1.0 / p.ctrl_rate_hz)

    def _fill_snapshot(self, s, setpoint_pa: float, cmd: TrackCommand, fan_rpm: float) -> None:
        est, sn = s.estimate, self._snap
        sn.t_s, sn.x_m, sn.y_m, sn.psi_rad = s.t_s, est.x_m, est.y_m, est.psi_rad
        sn.v_mps, sn.vy_mps, sn.psi_dot_rps, sn.health = est.v_mps, est.vy_mps, est.psi_dot_rps, est.health
        sn.dp_pa, sn.setpoint_pa = s.dp_pa, setpoint_pa
        sn.omega1_cmd_rps, sn.omega2_cmd_rps, sn.fan_cmd_rpm = cmd.omega1_rps, cmd.omega2_rps, fan_rpm

    def refresh_idle(self) -> None:
        """While simulated time stands still: read the hardware without stepping it (no new
        observation: the same sample), keep the telemetry true and run the failsafes (the
        ground-station one runs on the wall clock; any condition that holds makes time run
        again, see ``idle``). Nothing stateful is advanced, so the run stays repeatable."""
        s = self.hw.read()
        self._sample = s
        psi = s.estimate.psi_rad
        self._snap.dp_min_pa = self.model.dp_min(psi)
        self.failsafes.update(s.t_s)
        sp, _ = self.suction.setpoint(psi)
        # before the first tick the fan holds what the hardware started with: show the hold
        fan = self._last_fan if self._ticked else self.suction.initial_fan_rpm(sp)
        self._fill_snapshot(s, sp, self._last_cmd, fan)

    def _write_log(self, t, est, ref, err, cmd, fan, fan_rpm, dp, dp_min) -> None:
        lg = self.mcap
        lg.write("/estimate", t, (est.x_m, est.y_m, est.psi_rad, est.v_mps, est.psi_dot_rps, est.vy_mps,
                                  float(est.health),
                                  est.pos_sigma_m, est.psi_sigma_rad))
        lg.write_pose(t, est.x_m, est.y_m, est.psi_rad, child="base_link_estimate")
        if ref is not None:
            lg.write("/reference", t, (ref.x_m, ref.y_m, ref.psi_rad, ref.v_mps, ref.psi_dot_rps))
        if err is not None:
            lg.write("/errors", t, (err.ex_m, err.ey_m, err.epsi_rad, *err.gains))
        lg.write("/commands", t, (cmd.omega1_rps, cmd.omega2_rps, cmd.force1_n, cmd.force2_n,
                                  float(cmd.saturated), fan_rpm))
        lg.write("/pressure", t, (dp, fan.setpoint_pa, dp_min, dp - dp_min))

    def safe_state(self) -> None:
        """Tracks stopped, fan at the holding set-point (or what it holds now, if more)."""
        s = self.hw.read()
        sp, _ = self.suction.setpoint(s.estimate.psi_rad)
        hold = max(self.suction.initial_fan_rpm(sp), min(self._last_fan, self.params.fan_max_rpm))
        self.hw.write(TrackCommand(s.t_s, 0.0, 0.0), hold)
        self.armed = False
        self.plan = None
        self.mode = modes.HOLD
        self._log_mode("companion stopping")
        try:
            self._say(5, "companion stopping: tracks stopped, suction held")
            self.vehicle.heartbeat()
        except Exception:
            pass

    def stop(self) -> None:
        self._stop = True

    def run(self, duration_s: float | None = None, *, record_ticks: bool = False) -> None:
        """Fixed-rate loop until stop() (or duration_s of wall time), then the safe state."""
        period = 1.0 / self.params.ctrl_rate_hz
        t0 = self.wall_clock()
        next_t = t0
        try:
            while not self._stop:
                now = self.wall_clock()
                if duration_s is not None and now - t0 >= duration_s:
                    break
                if record_ticks:
                    self.tick_wall.append(now)
                ticks = 0
                for _ in range(self.speedup):
                    if self.hold_time_while_idle and self.idle:
                        break
                    self.tick()
                    ticks += 1
                if not ticks:  # time stands still
                    if now >= self._keepalive_at:  # keep the link up (and find out if it is)
                        self._keepalive_at = now + 0.25
                        getattr(self.hw, "keepalive", lambda: None)()
                    self.refresh_idle()
                self.vehicle.poll(now)
                next_t += period
                delay = next_t - self.wall_clock()
                # Wait for the next tick, answering the link as soon as a datagram arrives
                # (a mission upload is one round trip per item).
                while delay > 0:
                    if self.vehicle.wait_readable(delay):
                        self.vehicle.poll()
                    delay = next_t - self.wall_clock()
                if delay < -0.1:  # overloaded: do not try to catch up a backlog
                    next_t = self.wall_clock()
        finally:
            self.safe_state()

    def close(self) -> None:
        self.vehicle.close()
        getattr(self.hw, "close", lambda: None)()  # e.g. tells a SITL process to stop now
        if self.mcap is not None:
            self.mcap.event(self.hw.now(), "companion closed", "info", "companion")
            self.mcap.close()


# --- command line --------------------------------------------------------------------------
def load_hardware(spec: str, params: Params, **kw) -> Hardware:
    mod, _, fn = spec.partition(":")
    factory = getattr(importlib.import_module(mod), fn or "make_hardware")
    return factory(params, **kw)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="companion",
        description="The wall-climbing robot's companion: the MAVLink vehicle, its controllers, "
                    "suction and failsafes, at a fixed rate.")
    ap.add_argument("--config", type=Path, help="TOML file of parameters ({group: {name: value}}); "
                    "an optional [companion] table may give link, param_file, hardware")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                    help="override one parameter (repeatable)")
    ap.add_argument("--link", help=f"pymavlink connection to the ground station (default {DEFAULT_LINK}; "
                    "udpin:0.0.0.0:PORT to listen instead)")
    ap.add_argument("--param-file", type=Path,
                    help="JSON file keeping parameters set over MAVLink across restarts "
                         "(default wallclimb-params.json)")
    ap.add_argument("--hardware", help=f"MODULE:FACTORY building the hardware (default {DEFAULT_HARDWARE})")
    ap.add_argument("--speedup", type=int, default=1,
                    help="control ticks per period with simulated hardware; above 1, simulated time "
                         "stands still while the vehicle is idle, so runs repeat (see the module docstring)")
    ap.add_argument("--duration", type=float, help="stop after this many seconds (wall time)")
    ap.add_argument("--log", default=None, metavar="PATH",
                    help="MCAP log of the companion's own view (default logs/companion-<UTC time>.mcap; "
                         "'off' for none)")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    extra: dict = {}
    try:
        params = Params()
        if args.config:
            with open(args.config, "rb") as f:
                data = tomllib.load(f)
            extra = data.pop("companion", {}) or {}
            params = Params.from_mapping(data)
        params = params.with_assignments(args.sets)
    except (OSError, ValueError, tomllib.TOMLDecodeError) as e:
        print(f"companion: {e}", file=sys.stderr)
        return 2
    link = args.link or extra.get("link", DEFAULT_LINK)
    pfile = args.param_file or Path(extra.get("param_file", "wallclimb-params.json"))
    hwspec = args.hardware or extra.get("hardware", DEFAULT_HARDWARE)

    def log(sev: str, text: str) -> None:
        print(f"[{sev}] {text}", file=sys.stderr, flush=True)

    store = ParamStore(params, pfile, warn=lambda s: log("warning", s))
    try:
        hw = load_hardware(hwspec, store.params)
    except (ImportError, AttributeError, OSError, RuntimeError, ValueError) as e:
        # a missing module or driver, a serial port that will not open, no simulator answering
        print(f"companion: hardware {hwspec}: {e}", file=sys.stderr)
        return 2
    logarg = args.log if args.log is not None else extra.get("log")
    mcap = None
    if logarg != "off":
        path = (Path(logarg) if logarg else
                Path("logs") / time.strftime("companion-%Y%m%dT%H%M%SZ.mcap", time.gmtime()))
        try:
            mcap = open_log(path, hw, store.params, {"link": link, "hardware": hwspec,
                                                     "identity": store.params.mav_autopilot})
        except OSError as e:
            print(f"companion: cannot open log {path}: {e}", file=sys.stderr)
            return 2
        log("info", f"logging to {path}")
    app = Companion(store, hw, link, speedup=args.speedup, log=log, mcap=mcap)

    def on_signal(signum, frame):
        log("info", f"signal {signum}: stopping")
        app.stop()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    log("info", f"companion up: link {link}, identity {store.params.mav_autopilot}, "
                f"{store.params.ctrl_rate_hz:.0f} Hz")
    try:
        app.run(args.duration)
    finally:
        app.close()
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

