"""The control core: one control period's law, the same wherever the robot is flown.

``ControlCore.step`` takes the estimate, the path sample the mode wants followed (None: the
tracks stop; a ManualDrive: MANUAL's stick set-points, driven open loop, companion/manual.py)
and the chamber pressure reading, and gives the track and fan commands with one
``TickRecord`` of everything the period decided. The companion aboard (companion/app.py),
``sitl run``, the reproduction report, the lockstep check and the benchmarks all fly this
code: the modes and failsafes around it live in the vehicle (companion/app.py), the world
under it behind the Hardware boundary (companion/hardware.py).

Inside, in data-flow order: the drivable reference (companion/drivable.py, the heading a
skid-steered robot can hold on the path), the trajectory controller (FLCT or PID), then the
suction controller (companion/suction.py) on the commanded traction, its set-point raised
by the grip boost when the tracks slip or the robot creeps off the path, and through each
new path's start-up turn (companion/grip_boost.py; ``prepare`` starts it). A failsafe that asks
for full suction overrides the fan with ``fan_max_rpm``.
"""

from __future__ import annotations

from dataclasses import dataclass

from common.messages import FanCommand, Reference, StateEstimate, TrackCommand, TrackingErrors
from companion.model import RobotModel
from companion.params import Params
from companion.suction import SuctionController
from companion.drivable import DrivableReference
from companion.manual import ManualDrive
from companion.trajectory import make_controller


@dataclass(slots=True)
class TickRecord:
    """What one control period saw and decided (the companion's log channels are its fields)."""
    t_s: float
    estimate: StateEstimate
    dp_pa: float  # the pressure reading the suction controller used
    dp_min_pa: float  # dp_min at the estimated heading
    reference: Reference | None  # the drivable reference followed, None while the tracks stop
    errors: TrackingErrors | None  # the controller's errors on the estimate
    command: TrackCommand
    fan: FanCommand  # the suction controller's output (its set-point)
    fan_rpm: float  # the fan command sent (fan_max_rpm under a full-suction failsafe)


class ControlCore:
    """The model, the drivable reference, the trajectory and suction controllers, built from
    one parameter set. ``vy_is_measured``: the estimate's lateral speed is an independent
    measurement of the sideslip (DrivableReference says why it matters). ``carry``: the core
    this one replaces after a parameter change; what it learnt of the robot on its wall (the
    grip boost, the sideslip's scales) and its suction loop (the fan's ramp, the integrator)
    go on here, so a PARAM_SET neither drops the boost nor lets the fan command jump (a new
    loop had stepped it 26878 -> 17438 rpm in one tick, boost 1.5 lost). ``fan_rpm``: without
    ``carry``, the fan command the hardware was last sent (start-up's, robot_devices.py), where
    the suction loop's ramp starts."""

    def __init__(self, p: Params, *, vy_is_measured: bool = False, carry: ControlCore | None = None,
                 fan_rpm: float | None = None) -> None:
        self.p = p
        self.model = RobotModel(p)
        self.ctrl = make_controller(p, self.model)
        self.drivable = DrivableReference(self.model, vy_is_measured=vy_is_measured)
        if carry is not None:
            self.suction = carry.suction.retuned(p, self.model)
            self.drivable.learnt_from(carry.drivable)
        else:
            self.suction = SuctionController(p, self.model)
            if fan_rpm is not None:
                self.suction.sent(fan_rpm)

    @classmethod
    def on(cls, p: Params, hw, carry: ControlCore | None = None) -> ControlCore:
        """The core for hardware ``hw`` (its optional vy_is_measured and fan_rpm_sent,
        companion/hardware.py)."""
        return cls(p, vy_is_measured=getattr(hw, "vy_is_measured", False), carry=carry,
                   fan_rpm=getattr(hw, "fan_rpm_sent", None))

    def prepare(self, trajectory, defer: bool = False) -> None:
        """Before following a new trajectory: reset the controller's integrators and build
        the drivable reference's tables now, not inside a control period. ``defer``: only
        queue them, to be built in the fixed-rate loop's idle time (the real-time loop,
        companion/scheduler.py; companion/sideslip_tables.py says why); a piece reached
        before its table is built is driven on a stand-in."""
        self.ctrl.reset()
        self.suction.grip.start()
        if not defer:
            self.drivable.prepare(trajectory)
            return
        from companion.sideslip_tables import builder_of
        builder_of(self.drivable).enqueue(trajectory)

    def step(self, t_s: float, est: StateEstimate, dp_pa: float, path: Reference | ManualDrive | None,
             full_suction: bool = False) -> TickRecord:
        """One control period: commands for the tracks and the fan (the suction controller
        runs whatever the tracks are asked)."""
        dp_min = self.model.dp_min(est.psi_rad)
        ref = err = None
        accel = 0.0
        turning = False
        if path is None:
            cmd = TrackCommand(t_s, 0.0, 0.0)
        elif type(path) is ManualDrive:
            cmd, accel, turning = path.command(t_s, self.p), path.a_mps2, path.psi_dot_rps != 0.0
        else:
            ref = self.drivable(path, est)
            cmd, err = self.ctrl.update(est, ref, dp_pa)
            accel = self.ctrl.last_accel_demand
            turning = ref.psi_dot_rps != 0.0
        self.suction.grip.update(t_s, est, None if err is None else err.ey_m)
        fan = self.suction.update(t_s, est.psi_rad, dp_pa, cmd, accel, est.v_mps, turning)
        fan_rpm = self.p.fan_max_rpm if full_suction else fan.fan_rpm
        self.suction.sent(fan_rpm)  # bumpless: an override is where the fan's ramp goes on from
        return TickRecord(t_s, est, dp_pa, dp_min, ref, err, cmd, fan, fan_rpm)

    def holding_fan_rpm(self, psi_rad: float, fan_now_rpm: float = 0.0) -> float:
        """The fan speed that holds the robot parked at heading psi_rad: the suction
        set-point's steady fan speed, or what the fan turns now if that is more."""
        sp, _ = self.suction.setpoint(psi_rad)
        return max(self.suction.initial_fan_rpm(sp), min(fan_now_rpm, self.p.fan_max_rpm))

    def hold_fan(self, psi_rad: float, fan_now_rpm: float = 0.0) -> float:
        """``holding_fan_rpm``, for a command sent outside ``step`` (a safe state): the suction
        loop goes on from it (bumpless, companion/suction.py)."""
        rpm = self.holding_fan_rpm(psi_rad, fan_now_rpm)
        self.suction.sent(rpm)
        return rpm
