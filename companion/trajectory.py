"""Trajectory tracking controllers: the paper's FLCT (eq. 38-43) and its PID baseline
(eq. 41-42). Both map (estimate, reference) to sprocket speed commands.

Shared pieces: the Kanayama errors in the body frame and their rates.
"""

from __future__ import annotations

import math

from common.angles import wrap_pi
from common.messages import Reference, StateEstimate, TrackCommand, TrackingErrors
from companion.model import RobotModel
from companion.noise_floor import noise_heading_rad, shrunk_lateral_error
from companion.params import Params

# Below this track speed (m/s) the slip ratio loses meaning; the FLCT asks for a slip
# speed instead (rw - V = i * V_SLIP_FLOOR). Matches the order of a real speed loop's
# resolution; the plant's own regularisation is a separate, smaller number.
V_SLIP_FLOOR = 0.005


def tracking_errors(est: StateEstimate, ref: Reference) -> tuple[float, float, float]:
    """(ex, ey, e_psi): reference minus robot, in the robot's body frame (eq. 38)."""
    dx, dy = ref.x_m - est.x_m, ref.y_m - est.y_m
    c, s = math.cos(est.psi_rad), math.sin(est.psi_rad)
    return c * dx + s * dy, -s * dx + c * dy, wrap_pi(ref.psi_rad - est.psi_rad)


def _clip(x: float, lim: float) -> float:
    return lim if x > lim else -lim if x < -lim else x


class _RateFilter:
    """Derivative by backward difference through a first-order low-pass (time constant tau)."""

    __slots__ = ("tau", "prev", "value")

    def __init__(self, tau: float) -> None:
        self.tau, self.prev, self.value = tau, None, 0.0

    def update(self, x: float, dt: float) -> float:
        if self.prev is not None and dt > 0.0:
            raw = (x - self.prev) / dt
            a = dt / (self.tau + dt)
            self.value += a * (raw - self.value)
        self.prev = x
        return self.value

    def reset(self) -> None:
        self.prev, self.value = None, 0.0


class FLCT:
    """Fuzzy-logic computed-torque trajectory controller (paper 3.2).

    desired twist (eq. 40): v_d = vr cos e_psi + Kx ex, w_d = wr + vr (Ky ey + Kpsi sin e_psi)
    computed torque (eq. 43): B_bar tau = M_bar (v_d_dot + Kp e_v + Kd e_v_dot) + C_bar v
                                           + F1_bar + F2_bar + G_bar + S_bar (seal drag, ours)
    then the inverse of Wong's law gives each track's slip for its force, and the sprocket
    speed that makes the desired track speed with that slip. Ky, Kpsi, Kp come from the
    fuzzy gain scheduler on (ey, e_psi).

    Beyond the paper: the tracks are stiff (K = 1 cm), so a force asked of them moves the
    sprocket speed by little (dV/dF ~ 2e-4 m/s per N): the computed-torque force sets the
    slip, a feed-forward, but cannot correct a twist error by itself. And the slip law
    knows only longitudinal slip, while in a skid turn the tracks also slide sideways and
    deliver less than Wong's force, so the twist lags by tens of percent. The twist error
    therefore also acts on the track speed targets, proportionally (twist_Kfb) and
    integrally (twist_Ki, frozen while saturated). On the estimate the lateral error is
    shrunk inside the position noise band (companion/noise_floor.py).
    """

    def __init__(self, p: Params, model: RobotModel | None = None, scheduler=None) -> None:
        from companion.fuzzy import GainScheduler  # the scheduler builds its surface once

        self.p = p
        self.model = model or RobotModel(p)
        self.scheduler = scheduler or GainScheduler(p)
        self.dt_nominal = 1.0 / p.ctrl_rate_hz
        self._ev_rate = (_RateFilter(0.05), _RateFilter(0.05))
        self._s0_rate = _RateFilter(0.1)
        self._t_prev: float | None = None
        self._z_v = 0.0  # integral of the twist error (m and rad), see update()
        self._z_w = 0.0
        self._noise_rad = noise_heading_rad(p)
        self._f_prev = (0.0, 0.0)
        self._s0_prev: float | None = None  # skid-turn warm starts
        self._a1 = self._a2 = 0.0
        self.last_accel_demand = 0.0  # longitudinal acceleration asked (m/s^2), for the suction
        on = p.twist_feedback == "on"  # 'off': the paper's FLCT, speeds from the slip inversion alone
        self._kfb, self._ki = (p.twist_Kfb, p.twist_Ki) if on else (0.0, 0.0)

    def reset(self) -> None:
        for f in (*self._ev_rate, self._s0_rate):
            f.reset()
        self._t_prev = None
        self._z_v = self._z_w = 0.0
        self._f_prev = (0.0, 0.0)
        self._s0_prev, self._a1, self._a2 = None, 0.0, 0.0

    def update(self, est: StateEstimate, ref: Reference, dp_pa: float) -> tuple[TrackCommand, TrackingErrors]:
        p, mdl = self.p, self.model
        dt = self.dt_nominal if self._t_prev is None else min(max(est.t_s - self._t_prev, 1e-4), 0.1)
        self._t_prev = est.t_s
        ex, ey, epsi = tracking_errors(est, ref)
        ky, kpsi, kp = self.scheduler.gains(ey, epsi)
        # the lateral error shrunk inside the estimate's noise band (companion/noise_floor.py)
        ey_c, dey_c = shrunk_lateral_error(ey, ky / kpsi if kpsi > 0.0 else 0.0, est.pos_sigma_m,
                                           self._noise_rad, p.ctrl_noise_sigmas)
        kd = p.Kd_ratio * kp
        v, w = est.v_mps, est.psi_dot_rps
        vr, wr = ref.v_mps, ref.psi_dot_rps
        ce, se = math.cos(epsi), math.sin(epsi)

        # Desired twist and its rate (error rates from the kinematics, not differencing).
        v_d = _clip(vr * ce + p.Kx * ex, p.v_max_mps)
        w_d = _clip(wr + vr * (ky * ey_c + kpsi * se), p.yaw_rate_max_rps)
        ex_dot = w * ey - v + vr * ce
        ey_dot = -w * ex + vr * se
        epsi_dot = wr - w
        v_d_dot = ref.a_mps2 * ce - vr * se * epsi_dot + p.Kx * ex_dot
        w_d_dot = (ref.psi_ddot_rps2 + ref.a_mps2 * (ky * ey_c + kpsi * se)
                   + vr * (ky * dey_c * ey_dot + kpsi * ce * epsi_dot))

        e_v, e_w = v_d - v, w_d - w
        e_v_dot = self._ev_rate[0].update(e_v, dt)
        e_w_dot = self._ev_rate[1].update(e_w, dt)
        u_v = v_d_dot + kp * e_v + kd * e_v_dot
        u_w = w_d_dot + kp * e_w + kd * e_w_dot

        # Computed torque on the reduced model, at the measured pressure.
        fn1, fn2 = mdl.normal_loads(dp_pa, est.psi_rad)
        # The skid turn (companion/skid.py): s0, the tracks' slip lengths, their lateral force
        # and turning resistance, from the last tick's forces (they depend on s0 in turn),
        # warm-started. Faded out with tanh(|w| / s0_reg) as the turn stops, where static
        # friction holds the robot sideways and s0 loses its meaning.
        fade = math.tanh(abs(w) / p.s0_reg_rps)
        if fade > 1e-3:
            s0_raw, self._a1, self._a2, fy, mz = mdl.skid_turn(
                est.psi_rad, v, w, dp_pa, self._f_prev[0], self._f_prev[1], self._s0_prev,
                self._a1, self._a2, 1, 3)
            self._s0_prev = s0_raw
        else:
            s0_raw, fy, mz = 0.0, 0.0, 0.0
            self._s0_prev, self._a1, self._a2 = None, 0.0, 0.0
        s0 = fade * s0_raw
        s0_dot = self._s0_rate.update(s0, dt)
        d = mdl.reduced_dynamics(est.psi_rad, v, w, s0, s0_dot, dp_pa, fade * fy, fade * mz)
        rhs0 = (d.M[0][0] * u_v + d.M[0][1] * u_w + d.C[0][0] * v + d.C[0][1] * w
                + d.F1[0] + d.F2[0] + d.G[0] + d.S[0])
        rhs1 = (d.M[1][0] * u_v + d.M[1][1] * u_w + d.C[1][0] * v + d.C[1][1] * w
                + d.F1[1] + d.F2[1] + d.G[1] + d.S[1])
        hb = 0.5 * p.B
        # B_bar = [[1, 1], [-B/2, B/2]]: F1 + F2 = rhs0, (B/2)(F2 - F1) = rhs1.
        f1 = 0.5 * (rhs0 - rhs1 / hb)
        f2 = 0.5 * (rhs0 + rhs1 / hb)
        self._f_prev = (f1, f2)
        self.last_accel_demand = u_v

        # Inverse slip law: the sprocket speed giving the desired track speed at that slip,
        # with the twist feedback on the targets (the class docstring says why).
        i1, sat1 = mdl.slip_for_force(f1, fn1)
        i2, sat2 = mdl.slip_for_force(f2, fn2)
        v_t = v_d + self._kfb * e_v + self._ki * self._z_v
        w_t = w_d + self._kfb * e_w + self._ki * self._z_w
        # In a turn the tracks' slip follows the Coulomb skid law (slip length a_k, slip speed
        # a_k w): the larger of it and Wong's straight-line slip sets the sprocket speed.
        fade_t = math.tanh(abs(w_t) / p.s0_reg_rps)
        om1 = _turn_sprocket_speed(v_t - hb * w_t, i1, self._a1 * w_t * fade_t, p.r)
        om2 = _turn_sprocket_speed(v_t + hb * w_t, i2, self._a2 * w_t * fade_t, p.r)
        lim = p.motor_omega_max_rps
        sat = sat1 or sat2 or abs(om1) > lim or abs(om2) > lim
        if not sat and self._ki > 0.0:
            self._z_v = _clip(self._z_v + e_v * dt, p.twist_int_max / max(p.twist_Ki, 1e-9))
            self._z_w = _clip(self._z_w + e_w * dt, p.twist_int_max / max(p.twist_Ki, 1e-9) / hb)
        cmd = TrackCommand(est.t_s, _clip(om1, lim), _clip(om2, lim), f1, f2, sat)
        return cmd, TrackingErrors(est.t_s, ex, ey, epsi, (ky, kpsi, kp))


def _turn_sprocket_speed(track_speed: float, slip: float, turn_slip_mps: float, r: float) -> float:
    """Sprocket speed (rad/s) for track ground speed V: Wong's slip i (straight-line law)
    or, if larger, the skid turn's slip speed s_x = V - r w (companion/skid.py)."""
    om = _sprocket_speed(track_speed, slip, r)
    if abs(turn_slip_mps) > abs(track_speed - r * om):
        return (track_speed - turn_slip_mps) / r
    return om


def _sprocket_speed(track_speed: float, slip: float, r: float) -> float:
    """Sprocket speed (rad/s) for a desired track-over-wall speed V and slip i, where the
    slip carries the force's sign: driving (i > 0) runs the belt faster than V in the
    direction of the force, braking slower. For |V| >> 0 this is V / (r (1 - i sign V))."""
    if abs(track_speed) >= V_SLIP_FLOOR:
        # The force's sign decides: a forward force wants r w > V whatever the sign of V.
        denom = 1.0 - slip * math.copysign(1.0, track_speed)
        return track_speed / (r * max(denom, 0.05))
    return (track_speed + slip * V_SLIP_FLOOR) / r


class PID:
    """The paper's PID baseline (eq. 41-42), kinematic: no model, no pressure.

    e_delta = e_psi + atan(k_ey ey / v); u = Tp (e_delta + (1/Ti) int e_delta + Td e_delta_dot)
    w1 = vr / r + k_ex ex - u; w2 = vr / r + k_ex ex + u.
    """

    def __init__(self, p: Params) -> None:
        self.p = p
        self.dt_nominal = 1.0 / p.ctrl_rate_hz
        self._int = 0.0
        self._rate = _RateFilter(0.05)
        self._t_prev: float | None = None
        self.last_accel_demand = 0.0
        self._noise_rad = noise_heading_rad(p)

    def reset(self) -> None:
        self._int = 0.0
        self._rate.reset()
        self._t_prev = None

    def update(self, est: StateEstimate, ref: Reference, dp_pa: float) -> tuple[TrackCommand, TrackingErrors]:
        p = self.p
        dt = self.dt_nominal if self._t_prev is None else min(max(est.t_s - self._t_prev, 1e-4), 0.1)
        self._t_prev = est.t_s
        ex, ey, epsi = tracking_errors(est, ref)
        v = max(abs(ref.v_mps), 0.01)  # the reference speed: never divide by a stopped robot
        # the lateral error shrunk inside the estimate's noise band (companion/noise_floor.py)
        ey_c, _ = shrunk_lateral_error(ey, p.pid_k_ey / v, est.pos_sigma_m, self._noise_rad,
                                       p.ctrl_noise_sigmas)
        e_delta = epsi + math.atan(p.pid_k_ey * ey_c / v)
        lim = p.motor_omega_max_rps
        e_dot = self._rate.update(e_delta, dt)
        u_unint = p.pid_Tp * (e_delta + p.pid_Td * e_dot)
        base = ref.v_mps / p.r + p.pid_k_ex * ex
        # Anti-windup: integrate only while the sprockets are not at their limit.
        u_try = u_unint + p.pid_Tp * (self._int + e_delta * dt) / p.pid_Ti
        if abs(base) + abs(u_try) < lim:
            self._int += e_delta * dt
        u = u_unint + p.pid_Tp * self._int / p.pid_Ti
        om1, om2 = base - u, base + u
        sat = abs(om1) > lim or abs(om2) > lim
        cmd = TrackCommand(est.t_s, _clip(om1, lim), _clip(om2, lim), saturated=sat)
        return cmd, TrackingErrors(est.t_s, ex, ey, epsi)


def make_controller(p: Params, model: RobotModel | None = None):
    """The trajectory controller named by parameter 'controller'."""
    if p.controller == "flct":
        return FLCT(p, model)
    return PID(p)
