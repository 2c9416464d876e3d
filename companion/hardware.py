"""The hardware boundary: what the companion reads from and writes to the robot.

The companion never imports sitl/: it runs against any object with this shape. The
simulator's implementation is sitl/companion_sim.py; a real robot's drivers will be another.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from companion.messages import StateEstimate, TrackCommand


@dataclass(slots=True)
class HardwareSample:
    t_s: float  # hardware time of the sample
    estimate: StateEstimate  # pose and twist (from the estimator, or the truth in SITL)
    dp_pa: float  # chamber pressure difference, Pa (> 0 when sucking)


class Hardware(Protocol):
    #: True when hardware time advances only in step() (a simulator): the companion may then
    #: run it faster than real time. False for a real robot (step() only waits).
    lockstep: bool

    def now(self) -> float:
        """Hardware time, s."""

    def read(self) -> HardwareSample:
        """The latest estimate and chamber pressure."""

    def write(self, track: TrackCommand, fan_rpm: float) -> None:
        """Sprocket speed and fan speed commands (held until the next write)."""

    def step(self, dt_s: float) -> None:
        """Advance (lockstep) or let pass (real) dt_s of hardware time."""
