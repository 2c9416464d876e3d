"""The negative-pressure controller (paper 3.1, eq. 36-37) and its set-point.

Set-point, 'paper': p_sp = Ks dp_min(psi_est, gamma), the worst-case acceleration a_max
assumed at every instant. 'traction' (ours): p_sp = max(dp_min(psi_est, gamma),
Ks * static conditions (slip, tipping, steering), traction_margin * the pressure at which
each track delivers the force the trajectory controller asks for now plus a reserve). It
never goes below the paper's unmultiplied minimum at a_max, keeps the safety factor on
what holds the robot whatever the tracks do, and sizes traction by what is asked now.

While the reference turns, either rule is floored at Ks times the mean of dp_min over all
headings (parameter turn_pressure_floor; RobotModel.turn_floor_pa): a skid turn's sideslip
depends on the pressure, and is least predictable where the set-point dips to what the
steering condition alone needs; the drivable reference is built at that pressure
(RobotModel.turning_setpoint: the 'paper' rule with the floor; under 'traction' an
approximation, since that set-point follows the forces asked).
Fan speed: n = fan_ff sqrt(p_sp / k_fan) + Kpf e + Kif int e + Kdf de/dt, e = p_sp - dp.
The paper's feed-forward Kf p_psi is linear; a centrifugal fan's static pressure grows
with n^2, so the feed-forward inverts that. Integration stops while the command is at a
limit (anti-windup) and the command is rate limited. A falling set-point is rate limited;
a rising one passes at once.

Bumpless transfer: whatever the fan was last sent (``sent``: the full-suction failsafe's
fan_max_rpm, a safe state's holding speed) is where the rate limiter goes on from. Without
it the controller, run but overridden, had rate-limited its own command to 0 rpm against the
failsafe's high pressure, and on release the fan fell from full speed to that: measured on a
heavy robot (plant m 1.25x, mu 0.72x) on the paper circle, dp 9186 -> 653 Pa in 0.45 s with
dp_min 2005, and the robot slid (tests/test_grip_boost.py). The rate limit counts as a limit
for the anti-windup too.
"""

from __future__ import annotations

import math

from common.messages import FanCommand, TrackCommand
from companion.grip_boost import GripBoost
from companion.model import RobotModel
from companion.params import Params


class SuctionController:
    def __init__(self, p: Params, model: RobotModel | None = None) -> None:
        self.p = p
        self.model = model or RobotModel(p)
        self.grip = GripBoost(p)  # the set-point's multiplier from the tracks' slip (updated by the core)
        self._int = 0.0
        self._e_prev: float | None = None
        self._t_prev: float | None = None
        self._sp: float | None = None
        self._n_cmd: float | None = None
        self._n_out = math.nan  # this controller's last output, before any override
        self._int_held = 0.0

    def reset(self) -> None:
        self._int, self._e_prev, self._t_prev, self._sp, self._n_cmd = 0.0, None, None, None, None
        self._n_out, self._int_held = math.nan, 0.0

    def setpoint(self, psi: float, track: TrackCommand | None = None, accel_demand: float = 0.0,
                 dp_now: float = 0.0, v: float = 0.0, turning: bool = False) -> tuple[float, float]:
        """(set-point, dp_min) in Pa for heading psi (rad); ``turning``: the reference turns
        (the set-point is then at least the model's turn_floor_pa, parameter
        turn_pressure_floor); either times the grip boost (companion/grip_boost.py)."""
        sp, dp_min = self._rule(psi, track, accel_demand, dp_now, v)
        if turning:
            sp = max(sp, self.model.turn_floor_pa)
        return sp * self.grip.factor, dp_min

    def _rule(self, psi, track, accel_demand, dp_now, v) -> tuple[float, float]:
        p, mdl = self.p, self.model
        dp_min = mdl.dp_min(psi)
        if p.pressure_setpoint == "paper":
            return p.Ks * dp_min, dp_min
        static = mdl.dp_static(psi)
        reserve_n = 0.5 * p.m * p.traction_a_min_g * p.g
        if track is not None and math.isfinite(track.force1_n) and math.isfinite(track.force2_n):
            need = mdl.dp_for_track_forces(track.force1_n, track.force2_n, psi, reserve_n, dp_now, v)
        else:
            # A controller without a force model (PID): cover the acceleration it asks for.
            a = min(abs(accel_demand) + p.traction_a_min_g * p.g, p.a_max_g * p.g)
            need = mdl.dp_min(psi, a=a)
        # Never below the paper's minimum at a_max; the safety factor on what holds the robot
        # whatever the tracks do (slip, tipping, steering); a margin on the traction asked now.
        return max(dp_min, p.Ks * static, p.traction_margin * need), dp_min

    def retuned(self, p: Params, model: RobotModel) -> SuctionController:
        """This controller under new parameters (a parameter change): its loop state and its
        grip boost go on (the boost's parameters are config-only: the same law)."""
        self.p, self.model, self.grip.p = p, model, p
        return self

    def sent(self, fan_rpm: float) -> None:
        """The fan was sent ``fan_rpm`` this period (an override of this controller's output,
        or its output): the rate limiter goes on from there, and under an override the
        integrator keeps what it held before this period (it integrates only while its own
        output is what the fan gets)."""
        n = min(max(fan_rpm, 0.0), self.p.fan_max_rpm)
        if n != self._n_out:
            self._int = self._int_held
        self._n_cmd = n

    def initial_fan_rpm(self, setpoint_pa: float) -> float:
        return min(math.sqrt(max(setpoint_pa, 0.0) / self.p.fan_k_pa_per_rpm2), self.p.fan_max_rpm)

    def update(self, t_s: float, psi: float, dp_meas_pa: float, track: TrackCommand | None = None,
               accel_demand: float = 0.0, v_mps: float = 0.0, turning: bool = False) -> FanCommand:
        p = self.p
        dt = 1.0 / p.ctrl_rate_hz if self._t_prev is None else min(max(t_s - self._t_prev, 1e-4), 0.1)
        self._t_prev = t_s
        sp_raw, dp_min = self.setpoint(psi, track, accel_demand, dp_meas_pa, v_mps, turning)
        if self._sp is None or sp_raw >= self._sp:
            sp = sp_raw
        else:
            sp = max(sp_raw, self._sp - p.setpoint_rate_limit_pa_s * dt)
        self._sp = sp

        e = sp - dp_meas_pa
        de = 0.0 if self._e_prev is None else (e - self._e_prev) / dt
        self._e_prev = e
        n_ff = p.fan_ff * math.sqrt(max(sp, 0.0) / p.fan_k_pa_per_rpm2)
        n_unint = n_ff + p.fan_Kpf * e + p.fan_Kdf * de
        n_try = n_unint + p.fan_Kif * (self._int + e * dt)
        self._int_held = self._int  # what ``sent`` restores if this period's output is overridden
        if 0.0 < n_try < p.fan_max_rpm or (n_try >= p.fan_max_rpm and e < 0) or (n_try <= 0 and e > 0):
            self._int += e * dt
        n = min(max(n_unint + p.fan_Kif * self._int, 0.0), p.fan_max_rpm)
        if self._n_cmd is not None:
            step = p.fan_rate_limit_rpm_s * dt
            n_pid, n = n, min(max(n, self._n_cmd - step), self._n_cmd + step)
            if (n > n_pid and e < 0) or (n < n_pid and e > 0):
                # The rate limit is a limit too: no integration into it. Coming down from full
                # suction at 20000 rpm/s the integrator had taken -2335 Pa s (-18700 rpm) in
                # 0.8 s, and the fan fell past the set-point to a third of dp_min.
                self._int = self._int_held
        self._n_cmd = self._n_out = n
        return FanCommand(t_s, n, sp, dp_min)
