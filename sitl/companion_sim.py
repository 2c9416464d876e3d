"""The simulated robot behind the companion's Hardware boundary (companion/hardware.py), in
the companion's own process: the simulated world (sitl/world.py) with the estimator the
robot runs aboard, fed the sensor records as the HIL wire delivers them.

    python -m sitl.companion_sim [companion options]   # the companion on this hardware

``make_hardware(params)`` builds it (``companion --hardware sitl.companion_sim:make_hardware``
does the same); ``build_companion`` builds the whole companion on it for tests and
benchmarks; ``sitl run`` (sitl/runner.py) flies scenarios on it. Faults for failsafe tests
are attributes: ``health_override`` and ``dp_bias_pa``.
"""

from __future__ import annotations

import math
import sys

from companion.app import Companion
from companion.hardware import HardwareSample, ideal_estimate
from companion.mavlink.params_protocol import ParamStore
from common.messages import Health, PressureMeasurement, TrackCommand
from companion.params import Params
from estimator.ekf import Estimator
from mission.reference import Pose
from sitl.world import SimWorld


class SimHardware:
    lockstep = True

    def __init__(self, p: Params, x_m: float = 1.0, y_m: float = 1.0, psi_rad: float = math.pi / 2,
                 *, wire: bool = True, plant: Params | None = None) -> None:
        """``p``: what the companion and its estimator believe; ``plant``: the parameters the
        world runs on (default ``p``; sitl/plant_truth.py)."""
        self.p = p
        self.plant_params = plant if plant is not None else p
        self.world = SimWorld(self.plant_params, Pose(x_m, y_m, psi_rad), wire=wire, belief=p)
        self.use_ekf = p.estimator == "ekf"
        #: only the oracle gives the plant's own lateral speed (a measurement of the sideslip);
        #: the EKF's is drawn from its model (companion/drivable.py says why it matters)
        self.vy_is_measured = p.estimator == "oracle"
        self.health_override: Health | None = None
        self.dp_bias_pa = 0.0
        self.gauge_pa = float("nan")
        self.read_truth = self.world.truth()  # the truth at the last read()
        self.estimator = Estimator(p, initial=self.world.start_pose(), t_s=0.0) if self.use_ekf else None

    @property
    def plant(self):
        return self.world.plant

    @property
    def cmd(self) -> tuple[float, float, float]:
        return self.world.cmd

    def now(self) -> float:
        return self.world.time(self.world.plant.t_s)

    def read(self) -> HardwareSample:
        """The estimate on the sensor records that arrived since the last read (a second read
        at the same time sees no new record), and the freshest gauge reading."""
        tr = self.read_truth = self.world.truth()
        t = self.world.time(tr.t_s)
        dp = tr.dp_pa
        if self.use_ekf:
            for rec in self.world.observe(tr):
                self.estimator.update(rec)
                if isinstance(rec, PressureMeasurement):
                    self.gauge_pa = rec.dp_pa
            self.estimator.predict(t)
            est = self.estimator.estimate()
            if math.isfinite(self.gauge_pa):
                dp = self.gauge_pa
        else:
            est = ideal_estimate(tr, self.p.estimator)
        if self.health_override is not None:
            est.health = self.health_override
        return HardwareSample(t, est, dp + self.dp_bias_pa)

    def write(self, track: TrackCommand, fan_rpm: float) -> None:
        self.world.command(track.omega1_rps, track.omega2_rps, fan_rpm)

    def step(self, dt_s: float) -> None:
        self.world.step(dt_s)

    def new_events(self) -> list[tuple[str, float]]:
        """Plant events (detached, tipped, slid) since last asked, with their times."""
        return self.world.new_events()


def make_hardware(params: Params, **kw) -> SimHardware:
    return SimHardware(params, **kw)


def build_companion(params: Params, link=None, *, param_file=None, speedup: int = 1,
                    start=(1.0, 1.0, math.pi / 2), **kw) -> Companion:
    """The companion on simulated hardware; ``link`` a pymavlink URL, or None for no link."""
    store = ParamStore(params, param_file)
    hw = SimHardware(store.params, *start)
    return Companion(store, hw, link, speedup=speedup, **kw)


def main(argv: list[str] | None = None) -> int:
    from companion.cli import main as companion_main
    return companion_main(argv, default_hardware="sitl.companion_sim:make_hardware",
                          prog="python -m sitl.companion_sim")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
