"""The hardware boundary: what the companion reads from and writes to the robot.

The companion never imports sitl/: it runs against any object with this shape. Three exist:
the simulator in the companion's own process (sitl/companion_sim.py), the simulator as its
own process over MAVLink HIL (companion/hw_hil.py), and the real robot's drivers composed
with the estimator (companion/hw_robot.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from common.messages import Health, StateEstimate, TrackCommand


def ideal_estimate(tr, mode: str) -> StateEstimate:
    """A simulator's truth as the controllers may read it (parameter ``estimator``).

    'truth' is what an ideal estimator of the sensed states could give: position (UWB), heading
    and yaw rate (IMU), forward speed (encoders) exact; the lateral speed, which no sensor
    aboard measures (the EKF draws it from its sideslip model), unknown (NaN). 'oracle' adds
    the plant's own lateral speed: for comparisons only, a robot cannot have it."""
    vy = tr.vy_mps if mode == "oracle" else float("nan")
    return StateEstimate(tr.t_s, tr.x_m, tr.y_m, tr.psi_rad, tr.vx_mps, tr.psi_dot_rps, Health.OK,
                         vy_mps=vy)


@dataclass(slots=True)
class HardwareSample:
    t_s: float  # hardware time of the sample
    estimate: StateEstimate  # pose and twist (from the estimator, or the truth in SITL)
    dp_pa: float  # chamber pressure difference, Pa (> 0 when sucking)


class Hardware(Protocol):
    #: True when hardware time advances only in step() (a simulator): the companion may then
    #: run it faster than real time. False for a real robot: time passes on its own, the
    #: companion's loop paces itself on the wall clock, and step() returns at once.
    lockstep: bool

    # Optional:
    # - keepalive(): called about every 0.25 s while a lockstep companion holds simulated
    #   time still (companion/scheduler.py), so a simulator does not take it for gone;
    # - vy_is_measured: the estimate's lateral speed is a measurement of the sideslip (a
    #   simulator's oracle, estimator='oracle'), default False (companion/drivable.py
    #   DrivableReference);
    # - fan_rpm_sent: the fan command last written (None before any): where the companion's
    #   suction loop starts its ramp (start-up writes the fan before the companion exists,
    #   companion/robot_devices.py wait_ready);
    # - estimator: the estimator aboard (its health reasons, its parameters' restart check);
    # - a simulator's read_truth (the truth at the last read) and new_events() (plant events
    #   since last asked), which `sitl run` and the lockstep check judge a flight by.

    def now(self) -> float:
        """Hardware time, s."""

    def read(self) -> HardwareSample:
        """The latest estimate and chamber pressure."""

    def write(self, track: TrackCommand, fan_rpm: float) -> None:
        """Sprocket speed and fan speed commands (held until the next write)."""

    def step(self, dt_s: float) -> None:
        """Advance dt_s of hardware time (lockstep); nothing on a real robot."""
