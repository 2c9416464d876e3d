"""The simulated robot behind the companion's Hardware boundary (companion/hardware.py).

``make_hardware(params)`` is what ``companion --hardware sitl.companion_sim:make_hardware``
(the default) loads; ``build_companion`` builds the whole companion on it for tests and
benchmarks. The plant, sensors and estimator are stepped as sitl/runner.py steps them
(controllers held over the plant steps of one control period). Faults for failsafe tests
are attributes of the world: ``health_override`` and ``dp_bias_pa``.
"""

from __future__ import annotations

import math

import numpy as np

from companion.app import Companion
from companion.hardware import HardwareSample
from companion.mavlink.params_protocol import ParamStore
from companion.messages import Health, PressureMeasurement, TrackCommand
from companion.model import RobotModel
from companion.params import Params
from companion.suction import SuctionController
from sitl.plant import Plant
from sitl.runner import truth_estimate


class SimHardware:
    lockstep = True

    def __init__(self, p: Params, x_m: float = 1.0, y_m: float = 1.0, psi_rad: float = math.pi / 2) -> None:
        self.p = p
        suction = SuctionController(p, RobotModel(p))
        sp0, _ = suction.setpoint(psi_rad)
        sp0 = min(sp0, 0.99 * p.fan_k_pa_per_rpm2 * p.fan_max_rpm ** 2 / (1.0 + p.leak_amp))
        self.plant = Plant.steady(p, sp0, x_m, y_m, psi_rad)
        self.substeps = max(1, int(round(p.plant_rate_hz / p.ctrl_rate_hz)))
        self.cmd = (0.0, 0.0, suction.initial_fan_rpm(sp0))
        self.health_override: Health | None = None
        self.dp_bias_pa = 0.0
        self.use_ekf = p.estimator == "ekf"
        self.gauge_pa = float("nan")
        if self.use_ekf:
            from estimator.ekf import Estimator
            from sitl.sensors import SensorSuite
            self.sensors = SensorSuite(p, np.random.default_rng(p.seed))
            self.estimator = Estimator(p, initial=(x_m, y_m, psi_rad), t_s=0.0)

    def now(self) -> float:
        return self.plant.t_s

    def read(self) -> HardwareSample:
        tr = self.plant.truth()
        dp = tr.dp_pa
        if self.use_ekf:
            for rec in self.sensors.poll(tr):
                self.estimator.update(rec)
                if isinstance(rec, PressureMeasurement):
                    self.gauge_pa = rec.dp_pa  # the freshest reading, as hw_hil gives it
            self.estimator.predict(tr.t_s)
            est = self.estimator.estimate()
            if math.isfinite(self.gauge_pa):
                dp = self.gauge_pa
        else:
            est = truth_estimate(tr)
        if self.health_override is not None:
            est.health = self.health_override
        return HardwareSample(tr.t_s, est, dp + self.dp_bias_pa)

    def write(self, track: TrackCommand, fan_rpm: float) -> None:
        self.cmd = (track.omega1_rps, track.omega2_rps, fan_rpm)

    def step(self, dt_s: float) -> None:
        n = max(1, int(round(dt_s * self.p.plant_rate_hz)))
        self.plant.step(self.cmd[0], self.cmd[1], self.cmd[2], n)


def make_hardware(params: Params, **kw) -> SimHardware:
    return SimHardware(params, **kw)


def build_companion(params: Params, link: str, *, param_file=None, speedup: int = 1,
                    start=(1.0, 1.0, math.pi / 2), **kw) -> Companion:
    store = ParamStore(params, param_file)
    hw = SimHardware(store.params, *start)
    return Companion(store, hw, link, speedup=speedup, **kw)
