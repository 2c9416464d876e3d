"""The grip boost: the suction set-point raised when the tracks slip more than the model explains.

The set-point Ks dp_min is computed from the believed mass and friction. A robot heavier, or
a wall more slippery, than believed gets less grip than the margin assumes, and the tracks
show it before the body slides: they slip lengthwise beyond the estimator's prior (its slip
state, StateEstimate.slip_excess) or the body moves sideways beyond the skid turn's sideslip
(its residual lateral speed, vy_excess_mps). More pressure is more normal force, so more
friction: the boost multiplies the set-point by

    b = max over the flight of 1 + grip_slip_gain max(<slip> - grip_slip_ref, 0)
                                 + grip_vy_gain max(<|vy|> - grip_vy_ref_mps, 0),

capped at grip_boost_max, <.> a first-order low-pass of grip_tau_s, fed only while the
estimate is healthy. It only ever rises (a wall that gripped less once is not trusted again
until the companion restarts) and nothing on the link can lower it: its parameters are
config-only. The fan saturates at fan_max_rpm if b Ks dp_min is beyond it: the robot's limit,
the safe state.

Measured (2-core machine, EKF, tau 1 s; docs/design.md): over the 21 shipped scenarios on the
nominal plant the two low-passed signals peak at 0.097 and 10.6 mm/s; in the 37 runs that
slid in the robustness campaign (flown again with the suction loop's bumpless return, without
the boost) at 0.60 and 23 mm/s; the references 0.10 and 10 mm/s keep the
nominal runs at b <= 1.03 and would take 33 of the 37 above 1.05 (read off recordings of
those runs' estimates; the campaign flown with it is in docs/design.md).
"""

from __future__ import annotations

from common.messages import Health, StateEstimate
from companion.params import Params


class GripBoost:
    """The set-point's multiplier ``boost`` (>= 1), updated each control period."""

    def __init__(self, p: Params) -> None:
        self.p = p
        self.boost = 1.0
        self._slip = 0.0  # low-passed slip_excess (-)
        self._vy = 0.0  # low-passed |vy_excess| (m/s)
        self._t: float | None = None

    def update(self, t_s: float, est: StateEstimate) -> float:
        p = self.p
        if p.grip_boost != "on":
            return self.boost
        dt = 0.0 if self._t is None else min(max(t_s - self._t, 0.0), 0.1)
        self._t = t_s
        if est.health is not Health.OK:
            return self.boost  # the slip states of a degraded estimate are not evidence
        a = min(dt / p.grip_tau_s, 1.0)
        self._slip += a * (est.slip_excess - self._slip)
        self._vy += a * (abs(est.vy_excess_mps) - self._vy)
        want = (1.0 + p.grip_slip_gain * max(self._slip - p.grip_slip_ref, 0.0)
                + p.grip_vy_gain * max(self._vy - p.grip_vy_ref_mps, 0.0))
        if want > self.boost:
            self.boost = min(want, p.grip_boost_max)
        return self.boost
