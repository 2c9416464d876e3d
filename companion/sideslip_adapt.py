"""Adapting the drivable reference's sideslip to the robot and wall it is on, from the
lateral error the sensors measure.

The drivable heading (companion/drivable.py) is the path's course minus the sideslip the
believed model predicts: on arcs the skid turn's (about +-13 deg on the paper circle), on
straights the crab under the in-plane weight (about 0.5 deg). Both scale with the in-plane
weight against the tracks' lateral grip. When the robot is heavier or lighter, or the wall
more or less slippery, than the model believes, the true sideslip differs by a few degrees;
the robot then crabs off the path until the lateral feedback (shrunk inside the estimate's
noise band, companion/noise_floor.py) asks that much heading back: 1-3 cm off on the
robustness campaign's curves, and on a heavy robot driving straight 3-4 cm at 7-9 deg.

So the reference's sideslip is scaled by what the lateral error says, as an adaptive law
with the model's own sideslip as the regressor (a gradient law on one parameter, not an
integral of the error: a plain cross-track integral (ArduPilot L1's NAVL1_XTRACK_I) cannot
follow an error that turns with the heading around a circle, and measured worse, nominal
included; docs/design.md):
- in a turn the offset is k_turn x the model's, with
      dk_turn/dt = adapt_turn_gain x ey x r,   r = sign(off) min(|off| / adapt_turn_ref_deg, 1)
  (ey the lateral error, reference minus robot, body frame, > 0 with the path on the robot's
  left; off = -beta, the model's heading offset, psi_r = course + off). Too much offset
  turns the heading, and the course with it, to the left of the path's: the robot drifts
  left of the path (ey < 0) and k falls. r normalises the step so learning does not stall
  where the model's sideslip is small, and carries its sign.
- on a straight the crab offset is k_crab x the model's, with
      d(k_crab off)/dt = adapt_crab_gain x ey
  (a heading rate per metre of error: the crab is too small in the model for a scale's
  gradient to learn in time; stored as a scale so it carries to straights of other
  courses), the crab limited to adapt_crab_max_deg.
Learning runs only while the robot is within adapt_window_m of the path (a start-up offset
or a disturbance is the feedback's to correct, not evidence about the sideslip), while the
reference moves and while the estimate's health is OK; k_turn stays within [1 / adapt_turn_scale_max, adapt_turn_scale_max].
The scales persist across segments and missions: they describe the robot on its wall.
Where the estimate carries a measured lateral speed (the oracle), the drivable reference's
own s0 learning acts instead (parameter sideslip_learning).
"""

from __future__ import annotations

import math

from common.messages import Health, Reference, StateEstimate
from companion.trajectory import tracking_errors

DT_MAX_S = 0.1  # a longer gap between calls (a pause, a stall) teaches nothing
CRAB_FLOOR_RAD = 0.002  # 0.11 deg: a model crab below it scales the learning step down


class SideslipAdaptation:
    def __init__(self, p) -> None:
        self.on = p.sideslip_adapt == "on"
        self.turn_gain = p.adapt_turn_gain
        self.crab_gain = p.adapt_crab_gain
        self.window_m = p.adapt_window_m
        self.turn_ref_rad = max(math.radians(p.adapt_turn_ref_deg), 1e-6)
        self.k_max = max(p.adapt_turn_scale_max, 1.0)
        self.crab_max_rad = math.radians(p.adapt_crab_max_deg)
        self.k_turn = 1.0
        self.k_crab = 1.0
        self._t_prev: float | None = None

    def learnt_from(self, old: SideslipAdaptation) -> None:
        """Go on from ``old``'s scales (a parameter change: they describe the robot on its wall)."""
        self.k_turn, self.k_crab, self._t_prev = old.k_turn, old.k_crab, old._t_prev

    def _lateral_error(self, ref: Reference, est: StateEstimate | None, t_s: float) -> float | None:
        """ey where this call may learn, else None; keeps the time of the last call."""
        dt = 0.0 if self._t_prev is None else t_s - self._t_prev
        self._t_prev = t_s
        if (not self.on or est is None or est.health != Health.OK or ref.v_mps <= 0.0
                or not 0.0 < dt <= DT_MAX_S):  # a degraded estimate (a UWB blackout) drifts: no evidence
            return None
        ey = tracking_errors(est, ref)[1]
        if not abs(ey) < self.window_m:  # NaN included
            return None
        return ey * dt

    def turn(self, ref: Reference, est: StateEstimate | None, off_rad: float) -> float:
        """The scale on the turning offset this tick (after learning from this sample)."""
        ey_dt = self._lateral_error(ref, est, ref.t_s)
        if ey_dt is not None:
            r = math.copysign(min(abs(off_rad) / self.turn_ref_rad, 1.0), off_rad)
            k = self.k_turn + self.turn_gain * ey_dt * r
            self.k_turn = min(max(k, 1.0 / self.k_max), self.k_max)
        return self.k_turn  # 1 while off: _lateral_error never lets it learn

    def crab(self, ref: Reference, est: StateEstimate | None, off_rad: float) -> float:
        """The crab offset to use (rad) for the model's ``off_rad`` on this straight."""
        if not self.on:
            return off_rad
        ey_dt = self._lateral_error(ref, est, ref.t_s)
        if ey_dt is not None and off_rad != 0.0:
            # the heading moves at crab_gain x ey, less where the model's crab is below the
            # floor (driving nearly straight up or down: no evidence about the crab's size)
            mag = max(abs(off_rad), CRAB_FLOOR_RAD)
            k = self.k_crab + self.crab_gain * ey_dt / math.copysign(mag, off_rad)
            # never the crab's opposite (gravity's side is known), never beyond its limit
            self.k_crab = min(max(k, 0.0), self.crab_max_rad / mag)
        return min(max(self.k_crab * off_rad, -self.crab_max_rad), self.crab_max_rad)
