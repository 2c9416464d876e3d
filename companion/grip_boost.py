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
estimate is healthy. Two more pieces of evidence and one floor (campaign figures in
docs/design.md):
- the start-up floor: from a new path's start (ControlCore.prepare) the factor is at least
  grip_start_boost until the robot has stayed within grip_start_window_m of the path for
  grip_start_settle_s, then ramps to 1 over grip_start_ramp_s. The start-up turn asks the
  most traction of the flight, before 1 s of slip is evidence: on the campaign's heaviest
  robots on its most slippery walls it slid at 0.8-3.9 s, or dipped below the true dp_min.
- slip seen under the floor counts at the learnt pressure: at small slip Wong's shear law
  gives i ~ F / (mu N), so the signals are multiplied by factor / boost. Without it the floor
  hid the evidence: the boost stayed at 1, and when the floor came down the robot crabbed.
- creep: once converged, the lateral error low-passed beyond grip_creep_ref_m adds
  grip_creep_gain per metre. A heavy robot on a slippery wall crabbing on a straight line
  sits 3-4 cm off the path while the tracks show neither slip.
The boost only ever rises (a wall that gripped less once is not trusted again
until the companion restarts) and nothing on the link can lower it: its parameters are
config-only. The fan saturates at fan_max_rpm if b Ks dp_min is beyond it: the robot's limit,
the safe state. The operator is told: each rise of ANNOUNCE_STEP (and reaching the cap) is a
STATUSTEXT of severity WARNING to the ground station and a warning event in the log, naming
the evidence (``say``, wired by companion/app.py). The start-up floor is routine and is not.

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


ANNOUNCE_STEP = 0.1  # the operator hears of the boost at 1.1x, 1.2x, ... (and at its cap)


class GripBoost:
    """The set-point's multiplier ``factor`` (>= 1): the boost learnt from the tracks
    (``boost``), floored at grip_start_boost from a new path's ``start`` until the robot has
    converged onto it, then ramped down. Updated each control period."""

    def __init__(self, p: Params) -> None:
        self.p = p
        self.boost = 1.0
        self._slip = 0.0  # low-passed slip_excess (-)
        self._vy = 0.0  # low-passed |vy_excess| (m/s)
        self._ey = 0.0  # low-passed |lateral error| once converged (m)
        self._t: float | None = None
        self._floor = 1.0  # the start-up floor now
        self._in_s = 0.0  # time spent inside grip_start_window_m since the floor was raised
        self._ramp_s: float | None = None  # time since the floor started down; None: held
        #: told (text) each time the boost has risen by ANNOUNCE_STEP since last told: the
        #: companion sends it to the ground station and logs it (companion/app.py)
        self.say = None
        self._told = 1.0

    def start(self) -> None:
        """A new path is about to be followed: its start-up turn gets the floor again."""
        self._floor, self._in_s, self._ramp_s, self._ey = self.p.grip_start_boost, 0.0, None, 0.0

    @property
    def factor(self) -> float:
        if self.p.grip_boost != "on":
            return 1.0
        return max(self.boost, self._floor)

    def update(self, t_s: float, est: StateEstimate, ey_m: float | None = None) -> float:
        """``ey_m``: the lateral error to the path while one is followed, else None."""
        p = self.p
        if p.grip_boost != "on":
            return self.boost
        dt = 0.0 if self._t is None else min(max(t_s - self._t, 0.0), 0.1)
        self._t = t_s
        if ey_m is not None:
            self._converge(dt, abs(ey_m))
        if est.health is not Health.OK:
            return self.boost  # the slip states of a degraded estimate are not evidence
        a = min(dt / p.grip_tau_s, 1.0)
        # Under the start-up floor the tracks slip at a higher pressure than the learnt boost
        # would hold: Wong's shear law at small slip is i ~ F / (mu N), so the slip and the
        # sideslip seen at factor x the set-point are taken as factor / boost times that.
        scale = self.factor / self.boost
        self._slip += a * (scale * est.slip_excess - self._slip)
        self._vy += a * (scale * abs(est.vy_excess_mps) - self._vy)
        creep = 0.0
        # converged once: drifting off is evidence (NaN, or a metre off, is not a creep)
        if ey_m is not None and self._ramp_s is not None and abs(ey_m) < 1.0:
            self._ey += a * (abs(ey_m) - self._ey)
            creep = p.grip_creep_gain * max(self._ey - p.grip_creep_ref_m, 0.0)
        want = (1.0 + p.grip_slip_gain * max(self._slip - p.grip_slip_ref, 0.0)
                + p.grip_vy_gain * max(self._vy - p.grip_vy_ref_mps, 0.0) + creep)
        if want > self.boost:
            self.boost = min(want, p.grip_boost_max)
            if self.say is not None and (self.boost >= self._told + ANNOUNCE_STEP
                                         or self.boost >= p.grip_boost_max > self._told):
                self._told = self.boost
                why = ("tracks slip" if self._slip > p.grip_slip_ref else
                       "sideslip" if self._vy > p.grip_vy_ref_mps else "creep off the path")
                self.say(f"suction raised: grip boost {self.boost:.2f}x ({why} beyond the model)")
        return self.boost

    def _converge(self, dt: float, ey: float) -> None:
        """Converged: the robot has been within grip_start_window_m of the path for
        grip_start_settle_s (``_ramp_s`` set; the creep evidence counts from then, floor or
        none). Then the floor comes down to 1 over grip_start_ramp_s (never up: before a
        ``start`` it is 1)."""
        p = self.p
        if self._ramp_s is None:
            self._in_s = self._in_s + dt if ey < p.grip_start_window_m else 0.0
            if self._in_s >= p.grip_start_settle_s:
                self._ramp_s = 0.0
            return
        if self._floor > 1.0:
            self._ramp_s += dt
            left = 1.0 - self._ramp_s / p.grip_start_ramp_s if p.grip_start_ramp_s > 0.0 else 0.0
            self._floor = min(self._floor, 1.0 + (p.grip_start_boost - 1.0) * max(left, 0.0))
