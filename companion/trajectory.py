"""Trajectory tracking controllers: the paper's FLCT (eq. 38-43) and its PID baseline
(eq. 41-42). Both map (estimate, reference) to sprocket speed commands.

Shared pieces: the Kanayama errors in the body frame and their rates.
"""

from __future__ import annotations

import math

from common.angles import wrap_pi
from common.messages import Reference, StateEstimate, TrackCommand, TrackingErrors
from companion.model import RobotModel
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


_TABLES: dict = {}  # (parameters, (v, w)) -> offset table, see DrivableReference._table


class DrivableReference:
    """Turns a path reference into the one the robot can drive: psi_r set to the heading at
    which the robot's centre moves along the path, and psi_dot_r to its rate.

    On a wall a turning skid-steered robot slides sideways at vy = s0 psi_dot (the paper's
    eq. 11, s0 from the lateral balance), so its heading differs from the path tangent by
    the sideslip angle beta, which changes with the heading itself (about +-13 deg on the
    paper's circle). psi_r = H(course) with H the fixed point of psi = course - beta(psi),
    and psi_dot_r = H'(course) * course_rate. On straight segments the reference is the
    path's own but for the crab angle: driving straight across the wall the tracks creep
    sideways under the in-plane weight (RobotModel.crab_angle, 0.5 deg heading sideways),
    so psi_r points that much uphill. H is tabulated once per (speed, turn rate) over the
    course angle: solving it costs ~40 ms, the lookup ~2 us; a crab angle ~4 ms, once per
    straight segment.
    """

    N_TABLE = 180  # 2 deg steps; the sideslip changes by < 1 deg per step
    SMOOTH_DEG = 12
    S0_GAIN = 0.1  # per call: a 0.1 s low-pass on the model's s0 error at 100 Hz

    def __init__(self, model: RobotModel, vy_is_measured: bool = False) -> None:
        """vy_is_measured: the estimate's vy is an independent measurement of the sideslip
        (the truth in SITL, or an estimator that observes it). With parameter
        sideslip_learning = 'auto' the model's s0 is corrected from vy only then: the EKF's
        vy is itself drawn from the sideslip model, and learning from it is circular (it
        took FLCT on the estimate from 6 mm to 37 mm lateral RMS on the paper's circle)."""
        self.model = model
        mode = model.p.sideslip_learning
        self.learn = mode == "on" or (mode == "auto" and vy_is_measured)
        # 'path': the paper's reference, the path's own tangent (no sideslip, no crab)
        self.path_heading = model.p.reference_heading == "path"
        self._tables: dict[tuple[float, float], list[float]] = {}
        self._last_vw, self._last_tab = (math.nan, math.nan), []
        self._crabs: dict[tuple[float, float], float] = {}
        self._last_crab: tuple[float, float] | None = None  # (course, offset) of the last straight
        self._params_key = tuple(model.p.as_dict().items())
        self._s0_bias = 0.0  # learnt error of the model's s0 (m), measured minus model
        self.pending = None  # a TableBuilder building the tables outside the tick (sideslip_tables.py)

    def _table(self, v: float, w: float) -> list[float]:
        if v == self._last_vw[0] and w == self._last_vw[1]:  # the same twist as last tick
            return self._last_tab
        tab = self._table_for(v, w)
        if getattr(tab, "not_ready", False):  # a stand-in (companion/sideslip_tables.py): ask again
            return tab
        self._last_vw, self._last_tab = (v, w), tab
        return tab

    def _table_for(self, v: float, w: float) -> list[float]:
        key = (round(v, 9), round(w, 9))
        tab = self._tables.get(key)
        if tab is None:
            # Shared by every DrivableReference of the same parameters (a campaign of runs
            # builds each table once): ~0.1 s per (speed, turn rate) pair.
            gkey = (self._params_key, key)
            tab = _TABLES.get(gkey)
            if tab is None:
                # While a TableBuilder (companion/sideslip_tables.py) builds them outside the
                # tick, take its table if done, else drive on its stand-in (not cached here).
                pending = self.pending
                tab = self._build(v, w) if pending is None else pending.take(key)
                if tab is None:
                    return pending.fallback(key, v, w)
                if len(_TABLES) > 256:
                    _TABLES.clear()
                _TABLES[gkey] = tab
            self._tables[key] = tab
        return tab

    def _build(self, v: float, w: float) -> list[float]:
        n = self.N_TABLE
        raw = [wrap_pi(self.model.heading_for_course(2.0 * math.pi * k / n, v, w) - 2.0 * math.pi * k / n)
               for k in range(n)]
        # dp_min switches between its conditions with kinks, and so does the sideslip at
        # the set-point pressure; the real pressure lags the set-point and rounds them. A
        # +-SMOOTH_DEG circular moving average keeps the heading reference's rate free of
        # steps (a 0.07 rad/s step at a kink set the robot oscillating).
        h = self.SMOOTH_DEG * n // 360
        tab = [sum(raw[(k + j) % n] for j in range(-h, h + 1)) / (2 * h + 1) for k in range(n)]
        tab.append(tab[0])
        return tab

    def prepare(self, trajectory) -> None:
        """Build the sideslip tables of every turning segment of a ReferenceTrajectory, and the
        crab angle of every straight one, now (about 50 ms and 4 ms each), so the control loop
        never stalls on the first tick of a segment."""
        for piece in trajectory.pieces:
            seg = piece.seg
            if hasattr(seg, "radius_m"):
                self._table(seg.speed_mps, piece.turn * seg.speed_mps / seg.radius_m)
            elif hasattr(seg, "length_m"):
                self._crab(piece.heading, seg.speed_mps)

    def _crab(self, course: float, v: float) -> float:
        """Heading offset on a straight segment: minus the model's crab angle (the tracks
        creep sideways under the in-plane weight), at the paper's set-point pressure."""
        key = (round(course, 9), round(v, 9))
        off = self._crabs.get(key)
        if off is None:
            gkey = (self._params_key, "crab", key)  # shared across runs, as the tables
            off = _TABLES.get(gkey)
            if off is None:
                mdl = self.model  # at the paper's straight-line set-point (a fan makes no suction < 0)
                off = -mdl.crab_angle(course, v, max(mdl.p.Ks * mdl.dp_min(course), 0.0))
                if len(_TABLES) > 256:
                    _TABLES.clear()
                _TABLES[gkey] = off
            self._crabs[key] = off
        return off

    def __call__(self, ref: Reference, est: StateEstimate | None = None) -> Reference:
        if self.path_heading:
            return ref
        if ref.v_mps <= 0.0:
            last = self._last_crab
            if ref.psi_dot_rps == 0.0 and last is not None and ref.psi_rad == last[0]:
                # Stopped at the end of a straight (a hold, the trajectory's end): keep the
                # heading it crabbed at rather than ask for a half-degree pivot on the spot.
                return Reference(ref.t_s, ref.x_m, ref.y_m, ref.psi_rad + last[1], 0.0, 0.0,
                                 ref.a_mps2, ref.psi_ddot_rps2)
            return ref
        if ref.psi_dot_rps == 0.0:
            off = self._crab(ref.psi_rad, ref.v_mps)
            self._last_crab = (ref.psi_rad, off)
            return Reference(ref.t_s, ref.x_m, ref.y_m, ref.psi_rad + off,
                             ref.v_mps, 0.0, ref.a_mps2, ref.psi_ddot_rps2)
        self._last_crab = None
        tab = self._table(ref.v_mps, ref.psi_dot_rps)
        n = self.N_TABLE
        u = (ref.psi_rad % (2.0 * math.pi)) / (2.0 * math.pi) * n
        k = min(int(u), n - 1)
        a = u - k
        offset = tab[k] + a * (tab[k + 1] - tab[k])
        slope = (tab[k + 1] - tab[k]) * n / (2.0 * math.pi)  # d(offset)/d(course)
        if (self.learn and est is not None and abs(est.psi_dot_rps) > 0.25 * abs(ref.psi_dot_rps)
                and math.isfinite(est.vy_mps)):  # an estimate that does not know vy teaches nothing
            # The model's sideslip misses the coupling of traction and lateral friction in a
            # skid turn (a few degrees where the tracks brake or pull hard). Measure the
            # centre-of-rotation shift s0 = vy / psi_dot and learn the model's error in it
            # (low-passed), then apply model + correction at the reference twist. Using the
            # measured sideslip itself would feed back the robot's own yaw rate (beta grows
            # with psi_dot) and oscillate where s0 < 0; low-passing s0 alone lags the fast
            # change of s0 with heading that the model does capture.
            # The robot's heading turns at the heading reference's rate, not the path's, and
            # its sideslip is s0 times that rate.
            to_s0 = ref.v_mps / (ref.psi_dot_rps * max(1.0 + slope, 0.2))
            s0_model = math.tan(-offset) * ref.v_mps / ref.psi_dot_rps
            s0 = est.vy_mps / est.psi_dot_rps
            lim = 0.5 * self.model.l
            s0 = lim if s0 > lim else -lim if s0 < -lim else s0
            self._s0_bias += self.S0_GAIN * (s0 - s0_model - self._s0_bias)
            s0_use = s0_model + self._s0_bias
            offset = -math.atan2(s0_use, to_s0)
        return Reference(ref.t_s, ref.x_m, ref.y_m, ref.psi_rad + offset, ref.v_mps,
                         ref.psi_dot_rps * (1.0 + slope), ref.a_mps2, ref.psi_ddot_rps2)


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
        kd = p.Kd_ratio * kp
        v, w = est.v_mps, est.psi_dot_rps
        vr, wr = ref.v_mps, ref.psi_dot_rps
        ce, se = math.cos(epsi), math.sin(epsi)

        # Desired twist and its rate (error rates from the kinematics, not differencing).
        v_d = _clip(vr * ce + p.Kx * ex, p.v_max_mps)
        w_d = _clip(wr + vr * (ky * ey + kpsi * se), p.yaw_rate_max_rps)
        ex_dot = w * ey - v + vr * ce
        ey_dot = -w * ex + vr * se
        epsi_dot = wr - w
        v_d_dot = ref.a_mps2 * ce - vr * se * epsi_dot + p.Kx * ex_dot
        w_d_dot = (ref.psi_ddot_rps2 + ref.a_mps2 * (ky * ey + kpsi * se)
                   + vr * (ky * ey_dot + kpsi * ce * epsi_dot))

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

        # Inverse slip law: the sprocket speed giving the desired track speed at that slip.
        # Beyond the paper: the tracks are stiff (K = 1 cm), so a force asked of them moves
        # the sprocket speed by little (dV/dF ~ 2e-4 m/s per N): the computed-torque force
        # sets the slip, a feed-forward, but cannot correct a twist error by itself. And the
        # slip law knows only longitudinal slip, while in a skid turn the tracks also slide
        # sideways and deliver less than Wong's force, so the twist lags by tens of percent.
        # The twist error therefore also acts on the track speed targets, proportionally
        # (twist_Kfb) and integrally (twist_Ki, frozen while saturated).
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
        e_delta = epsi + math.atan(p.pid_k_ey * ey / v)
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
