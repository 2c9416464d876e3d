"""The simulated world: the plant on its wall, the sensor suite, the HIL wire codec, and the
robot's start (parked, holding on by suction). One world serves the in-process runs
(sitl/companion_sim.py: ``sitl run``, the report, tests) and the SITL process
(sitl/sitl_process.py), so both start the same robot and see the same sensors.

Start: a robot that has been holding on the wall: the chamber at the suction set-point of
its initial heading, sprockets still. A fan too weak for that set-point holds what it can
(99% of its static maximum): that run shows what happens.

The wire codec (sitl/hil_codec.py) rounds the sensor records, times and commands as the HIL
link does, so an in-process run computes what the same run across two processes does.
"""

from __future__ import annotations

import math

import numpy as np

from companion.model import RobotModel
from companion.params import Params
from companion.suction import SuctionController
from mission.reference import Pose
from sitl.hil_codec import WireCodec
from sitl.plant import Plant
from sitl.sensors import Fault, SensorSuite

#: the /truth channel of the world's logs (the plant's state, as sitl/plant.py names it)
TRUTH_FIELDS = ("x_m", "y_m", "psi_rad", "vx_mps", "vy_mps", "psi_dot_rps", "omega1_rps",
                "omega2_rps", "fan_rpm", "dp_pa", "fn1_n", "fn2_n")
#: the /tracking channel: the true state against the reference the controllers were given;
#: dp_min at the true heading as the controllers' model has it and as the plant's is
TRACKING_FIELDS = ("ex_m", "ey_m", "epsi_rad", "dp_pa", "dp_min_pa", "dp_min_true_pa")


def holding_start(p: Params, psi_rad: float, belief: Params | None = None) -> tuple[float, float]:
    """(chamber pressure, fan speed) of a robot parked at heading psi_rad: the suction
    set-point the controllers believe in (``belief``, default ``p``), capped at what the
    plant's fan can hold (``p``), and the fan speed that holds it."""
    b = belief if belief is not None else p
    suction = SuctionController(b, RobotModel(b))
    sp, _ = suction.setpoint(psi_rad)
    sp = min(sp, 0.99 * p.fan_k_pa_per_rpm2 * p.fan_max_rpm ** 2 / (1.0 + p.leak_amp))
    return sp, min(math.sqrt(max(sp, 0.0) / p.fan_k_pa_per_rpm2), p.fan_max_rpm)  # the plant's fan


class SimWorld:
    """Plant, sensors and (optionally) the wire codec, stepped by the commands held over one
    control period (zero-order hold, as a motor driver holds its set-point)."""

    def __init__(self, p: Params, start: Pose, *, wire: bool = True, belief: Params | None = None) -> None:
        """``p``: the world's (the plant's) parameters; ``belief``: the controllers', which
        set the starting suction (default ``p``)."""
        self.p, self.start = p, start
        self.dp0_pa, fan0 = holding_start(p, start.psi_rad, belief)
        self.plant = Plant.steady(p, self.dp0_pa, start.x_m, start.y_m, start.psi_rad)
        self.sensors = SensorSuite(p, np.random.default_rng(p.seed))
        self.wire = WireCodec() if wire else None
        self.cmd = (0.0, 0.0, fan0)
        self.initial_fan_rpm = fan0
        self._seen: set[str] = set()

    def truth(self):
        return self.plant.truth()

    def inject(self, fault: Fault) -> None:
        """Fault injection: a sensor fault (sitl/sensors.py Fault, e.g. a gyro bias step at
        t_s) scheduled in the running world."""
        self.sensors.inject(fault)

    def time(self, t_s: float) -> float:
        """A time as the wire carries it."""
        return self.wire.time(t_s) if self.wire else t_s

    def start_pose(self) -> tuple[float, float, float]:
        """The start pose as the wire carries it (what an estimator is seeded with)."""
        s = self.start
        return self.wire.pose(s.x_m, s.y_m, s.psi_rad) if self.wire else (s.x_m, s.y_m, s.psi_rad)

    def observe(self, tr) -> list:
        """The sensor records that arrived by the truth's time (through the wire codec)."""
        recs = self.sensors.poll(tr)
        return list(self.wire.records(recs)) if self.wire else recs

    def command(self, omega1_rps: float, omega2_rps: float, fan_rpm: float) -> None:
        self.cmd = self.wire.commands(omega1_rps, omega2_rps, fan_rpm) if self.wire else \
            (omega1_rps, omega2_rps, fan_rpm)

    def step(self, dt_s: float) -> None:
        self.plant.step(self.cmd[0], self.cmd[1], self.cmd[2], max(1, int(round(dt_s * self.p.plant_rate_hz))))

    def new_events(self) -> list[tuple[str, float]]:
        """Plant events (detached, tipped, slid) not reported before, with their times."""
        events = self.plant.events
        if not events:
            return []
        new = [(name, te) for name, te in events.items() if name not in self._seen]
        self._seen.update(name for name, _ in new)
        return new
