"""The robot's state estimator: an extended Kalman filter on the wall plane.

State x = [X, Y, psi, v, psi_dot, b_g, vy, slip, b_yaw] (NX = 9): wall-frame position (m),
heading (rad, X to body x, CCW), forward ground speed (m/s), yaw rate (rad/s), gyro bias
(rad/s), lateral speed beyond the sideslip model (m/s), track slip beyond its prior (-) and
the IMU yaw's slow error (rad).

Why these states (issue 3; measured in closed loop against sitl/plant.py, where FLCT
manoeuvres far harder than a kinematic test): the 7-state filter had pose NEES 9.7 on
paper_straight and 105 on paper_circle. Per state, the position error ran along track with
a bias (the encoders read the track speed, 3-20% above the ground speed, with heading),
vy's error was 3x its sigma on the circle, the heading was overconfident where the
accelerometer carries manoeuvre accelerations, and the IMU yaw's slow error (fused as white
noise) pulled the heading wherever gravity was weighted down.

- slip: the encoders read z = (1 + i) v, i = ekf_slip_mean + ekf_slip_sin cos(gamma) sin(psi)
  + slip (Wong's law: slip grows with the traction, gravity along the track in the sin term;
  the plant gives i ~ 0.03 + 0.08 sin(psi) in a turn, ~0.005 on the line), the state a
  Gauss-Markov process (ekf_slip_sigma, ekf_slip_tau_s). Observable from UWB while moving.
- vy: a skid-steered track turns about a shifted centre, vy = s0 psi_dot. SideslipModel
  gives s0 from the friction balance (companion/model.py s0_balance) at the gauge's
  pressure; it explains 85-99% of vy's variance in closed loop. The state is the rest,
  Gauss-Markov with a variance that grows with the turn (ekf_vy_sigma_mps floor, plus
  ekf_vy_s0_sigma_m x psi_dot): an error in s0 matters only while turning.
- b_yaw: the IMU yaw = psi + b_yaw + white noise (ekf_yaw_bias_sigma_rad, _tau_s).

Process model (unicycle, constant speed and turn rate between steps, mid-point heading)
    vy_t = vy + vy_model(psi, v, psi_dot),  psi_m = psi + psi_dot dt / 2
    X' = X + (v cos(psi_m) - vy_t sin(psi_m)) dt,  Y' = Y + (v sin(psi_m) + vy_t cos(psi_m)) dt
    psi' = psi + psi_dot dt, v' = v, psi_dot' = psi_dot, b_g' = b_g,
    vy' = a vy, slip' = a_s slip, b_yaw' = a_y b_yaw   (a = exp(-dt / tau) each)
driven by white forward and yaw accelerations (ekf_q_accel_mps2, ekf_q_yaw_acc_rps2),
a random walk of the bias (ekf_q_gyro_bias_rps_rts), a heading random walk for the
heading references' slow errors not carried as states (accelerometer bias: 2 mg is 0.12 deg;
ekf_q_psi_rad_rts) and a small position noise (ekf_q_pos_mps).
F = df/dx is analytic (``jacobian_f``, tested against finite differences).

Measurements (each scalar or 2-D, Joseph-form update, P symmetrised after each):
- UWB position z = [X, Y], R = max(ekf_uwb_sigma_m, device sigma, floor)^2, gated on
  the Mahalanobis distance y^T S^-1 y <= ekf_uwb_gate_chi2 (chi-square, 2 dof). If every
  sample is rejected for ekf_uwb_reset_s the position is reset to the UWB (PX4 does the
  same on an innovation-check timeout). Optional tag velocity z = R(psi) [v, vy].
- IMU yaw z = psi + b_yaw, innovation wrapped to (-pi, pi], gated.
- Gyro z = psi_dot + b_g.
- Heading from gravity: the accelerometer's in-plane specific force is
  f = (a_x + g cos(gamma) sin psi, a_y + g cos(gamma) cos psi); with the rotating-frame
  terms removed (a_x ~ -vy psi_dot, a_y ~ v psi_dot), psi = atan2(f_x, f_y). Its noise is
  ekf_acc_sigma_mps2 plus ekf_acc_dist_gain x the running mean of (|f| - g cos gamma)^2: the
  unmodelled acceleration seen in the magnitude stands for the part across gravity (in
  closed loop on the circle it is 0.2-0.25 m/s^2 equivalent white, 5x the calm value).
  It cannot work where g cos(gamma) vanishes (floor, ceiling): skipped when |cos gamma| <
  ekf_acc_min_cos, and for samples whose in-plane magnitude is off g cos(gamma) by more than
  ekf_acc_mag_tol. There heading rests on the IMU yaw and gyro.
- Encoders z = ekf_enc_scale r (w1 + w2) / 2 = (1 + i(psi) + slip) v, noise ekf_enc_sigma_mps
  plus ekf_enc_slip_frac v (the fast slip chatter). The track difference is not used for
  yaw rate (skid steering: the kinematic yaw rate r(w2-w1)/B is far from the true one).

Late measurements: the PX4 EKF2 / ArduPilot EKF3 design. Every measurement is buffered
and the filter runs on a delayed horizon t_h = t - ekf_delay_s, fusing in time-stamp
order; an output predictor then carries the horizon state to t by integrating the
buffered gyro and encoder samples (speed = encoders / (1 + slip)). Its covariance is the
horizon P propagated with the predictor's own inputs (heading error from the bias error and
gyro noise, not from the filter's yaw-rate uncertainty and heading random walk, which made
the output heading sigma 3x too large). A measurement older than the horizon is fused at
the horizon as if current ('late' in stats) or dropped beyond ekf_late_max_s.

Health: DEGRADED when UWB, IMU or encoders have not been fused for their timeout (at
the horizon); 'heading' while the gravity heading's running NIS exceeds ekf_nis_warn;
'gyro' while the gyro check (integrated gyro against the gravity heading over
ekf_gyro_check_s, which also resets the bias) fails; 'baro' while the gauge is frozen. OK
again when all clear; FAILED when the position or heading sigma exceeds ekf_fail_*.
"""

from __future__ import annotations

import bisect
import itertools
import math
from typing import Any

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from companion.messages import (EncoderMeasurement, Health, ImuMeasurement, PressureMeasurement,
                                StateEstimate, UwbMeasurement)
from estimator.params import resolve

NX = 9
IX, IY, IPSI, IV, IW, IB, IVY, IS, IYB = range(NX)
_TWO_PI = 2.0 * math.pi


def wrap(a: float) -> float:
    """Angle to [-pi, pi)."""
    return (a + math.pi) % _TWO_PI - math.pi


class SideslipModel:
    """Lateral speed of a skid turn from the track-wall friction balance (companion/model.py
    s0_balance): the centre of rotation shifts by s0 until the tracks' lateral friction
    holds the in-plane gravity's lateral part and the centripetal force,

        s0 = -(G cos(gamma) cos(psi) + m v w) l tanh(w / s0_reg) / (2 mu_t F_N),  |s0| <= l/2
        vy_model = gain * s0 * w,

    F_N = dp A_p - G sin(gamma) from the gauge (off, vy_model = 0, until a pressure sample
    arrives). Against sitl/plant.py in closed loop it explains 85-99% of the variance of vy
    (gain 0.88 by least squares); the filter's vy state is the rest (Gauss-Markov)."""

    def __init__(self, p: Any, gain: float) -> None:
        self.gain = gain
        self.gcg = p.G * math.cos(math.radians(p.gamma_deg))
        self.gsg = p.G * math.sin(math.radians(p.gamma_deg))
        self.m, self.l, self.mu_t, self.ap = p.m, p.l, p.mu_t, p.Ap
        self.reg = p.s0_reg_rps
        self.lim = 0.5 * p.l
        self.c = 0.0  # gain l / (2 mu_t F_N); 0 = off

    def set_pressure(self, dp_pa: float) -> None:
        fn = dp_pa * self.ap - self.gsg
        self.c = self.gain * self.l / (2.0 * self.mu_t * fn) if fn > 0.0 and self.gain != 0.0 else 0.0

    def vy(self, psi: float, v: float, w: float) -> float:
        if self.c == 0.0:
            return 0.0
        s0 = -(self.gcg * math.cos(psi) + self.m * v * w) * self.c * math.tanh(w / self.reg)
        lim = self.gain * self.lim
        s0 = lim if s0 > lim else -lim if s0 < -lim else s0
        return s0 * w

    def grad(self, psi: float, v: float, w: float) -> tuple[float, float, float]:
        """(d vy / d psi, d vy / d v, d vy / d w)."""
        if self.c == 0.0:
            return 0.0, 0.0, 0.0
        a = self.gcg * math.cos(psi) + self.m * v * w
        th = math.tanh(w / self.reg)
        s0 = -a * self.c * th
        lim = self.gain * self.lim
        if abs(s0) >= lim:
            return 0.0, 0.0, (lim if s0 > 0 else -lim)
        ds_psi = self.gcg * math.sin(psi) * self.c * th
        ds_v = -self.m * w * self.c * th
        ds_w = -self.c * (self.m * v * th + a * (1.0 - th * th) / self.reg)
        return w * ds_psi, w * ds_v, s0 + w * ds_w


def _advance_pose(X: float, Y: float, psi: float, v: float, vy: float, w: float,
                  dt: float) -> tuple[float, float, float]:
    """The output predictor's step: the pose moved by (v, vy, w) over dt at the mid-step heading."""
    pm = psi + 0.5 * w * dt
    c, s = math.cos(pm), math.sin(pm)
    return X + (v * c - vy * s) * dt, Y + (v * s + vy * c) * dt, psi + w * dt


def f_state(x: np.ndarray, dt: float, vy_tau_s: float = 10.0, slip_tau_s: float = 5.0,
            ss: SideslipModel | None = None, yb_tau_s: float = 60.0) -> np.ndarray:
    """The process model x' = f(x, dt); ss adds the modelled sideslip to the vy state."""
    psi, v, w, vy = x[IPSI], x[IV], x[IW], x[IVY]
    vy_state = vy
    if ss is not None:
        vy = vy + ss.vy(psi, v, w)
    pm = psi + 0.5 * w * dt
    c, s = math.cos(pm), math.sin(pm)
    out = x.copy()
    out[IX] += (v * c - vy * s) * dt
    out[IY] += (v * s + vy * c) * dt
    out[IPSI] = psi + w * dt
    out[IVY] = vy_state * math.exp(-dt / vy_tau_s)
    out[IS] = x[IS] * math.exp(-dt / slip_tau_s)
    out[IYB] = x[IYB] * math.exp(-dt / yb_tau_s)
    return out


def jacobian_f(x: np.ndarray, dt: float, vy_tau_s: float = 10.0, slip_tau_s: float = 5.0,
               ss: SideslipModel | None = None, yb_tau_s: float = 60.0) -> np.ndarray:
    """F = df/dx at x."""
    psi, v, w, vy = x[IPSI], x[IV], x[IW], x[IVY]
    if ss is not None:
        vy = vy + ss.vy(psi, v, w)
    pm = psi + 0.5 * w * dt
    c, s = math.cos(pm), math.sin(pm)
    dxp = -(v * s + vy * c) * dt  # dX'/dpsi_m
    dyp = (v * c - vy * s) * dt  # dY'/dpsi_m
    F = np.eye(NX)
    F[IX, IPSI], F[IX, IV], F[IX, IW], F[IX, IVY] = dxp, dt * c, dxp * 0.5 * dt, -dt * s
    F[IY, IPSI], F[IY, IV], F[IY, IW], F[IY, IVY] = dyp, dt * s, dyp * 0.5 * dt, dt * c
    F[IPSI, IW] = dt
    F[IVY, IVY] = math.exp(-dt / vy_tau_s)
    F[IS, IS] = math.exp(-dt / slip_tau_s)
    F[IYB, IYB] = math.exp(-dt / yb_tau_s)
    if ss is not None and ss.c != 0.0:
        g_psi, g_v, g_w = ss.grad(psi, v, w)
        for row, k in ((IX, -dt * s), (IY, dt * c)):
            F[row, IPSI] += k * g_psi
            F[row, IV] += k * g_v
            F[row, IW] += k * g_w
    return F


def h_uwb_vel(x: np.ndarray) -> np.ndarray:
    """Wall-frame velocity R(psi) [v, vy]."""
    c, s, v, vy = math.cos(x[IPSI]), math.sin(x[IPSI]), x[IV], x[IVY]
    return np.array([v * c - vy * s, v * s + vy * c])


def jacobian_uwb_vel(x: np.ndarray) -> np.ndarray:
    c, s, v, vy = math.cos(x[IPSI]), math.sin(x[IPSI]), x[IV], x[IVY]
    H = np.zeros((2, NX))
    H[0, IPSI], H[0, IV], H[0, IVY] = -v * s - vy * c, c, -s
    H[1, IPSI], H[1, IV], H[1, IVY] = v * c - vy * s, s, c
    return H


def heading_from_specific_force(fx: float, fy: float, v: float, w: float) -> float:
    """psi from the in-plane specific force, centripetal part v psi_dot removed."""
    return math.atan2(fx, fy - v * w)


_E = np.eye(NX)
_H_PSI = _E[IPSI].copy()
_H_YAW = _E[IPSI] + _E[IYB]
_H_V = _E[IV].copy()
_H_GYRO = _E[IW] + _E[IB]
_H_POS = _E[:2].copy()


_KINDS = (UwbMeasurement, ImuMeasurement, EncoderMeasurement, PressureMeasurement)


class UnicycleEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the nonlinear unicycle prediction (predict_x overridden, F
    analytic) and a lean gated Joseph-form update for the scalar and 2-D measurements."""

    def __init__(self, vy_tau_s: float = 10.0, slip_tau_s: float = 5.0,
                 ss: SideslipModel | None = None, yb_tau_s: float = 60.0) -> None:
        super().__init__(dim_x=NX, dim_z=2)
        self.vy_tau_s = vy_tau_s
        self.slip_tau_s = slip_tau_s
        self.yb_tau_s = yb_tau_s
        self.ss = ss

    def predict_x(self, u: float = 0.0) -> None:
        """u is the step dt. Sets F at the prior state, then moves x through f."""
        self.F = jacobian_f(self.x, u, self.vy_tau_s, self.slip_tau_s, self.ss, self.yb_tau_s)
        self.x = f_state(self.x, u, self.vy_tau_s, self.slip_tau_s, self.ss, self.yb_tau_s)
        self.x[IPSI] = wrap(self.x[IPSI])

    def predict(self, u: float = 0.0) -> None:  # same as filterpy's, without the prior copies
        self.predict_x(u)
        self.P = self.F @ self.P @ self.F.T + self.Q

    def fuse_scalar(self, h: np.ndarray, innov: float, r: float, gate: float) -> tuple[bool, float]:
        """Fuse one scalar measurement with row h, innovation z - h(x), variance r.
        Returns (accepted, normalised squared innovation)."""
        P = self.P
        pht = P @ h
        s = float(h @ pht) + r
        d2 = innov * innov / s
        if d2 > gate:
            return False, d2
        k = pht / s
        ikh = _E - np.outer(k, h)
        self.P = ikh @ P @ ikh.T + r * np.outer(k, k)
        self.P = 0.5 * (self.P + self.P.T)
        self.x = self.x + k * innov
        self.x[IPSI] = wrap(self.x[IPSI])
        return True, d2

    def fuse_vector(self, H: np.ndarray, innov: np.ndarray, R: np.ndarray, gate: float) -> tuple[bool, float]:
        """Fuse a 2-D measurement (Joseph form). Returns (accepted, Mahalanobis d^2)."""
        P = self.P
        pht = P @ H.T
        S = H @ pht + R
        a, b, c, d = S[0, 0], S[0, 1], S[1, 0], S[1, 1]
        det = a * d - b * c
        Si = np.array([[d, -b], [-c, a]]) / det
        d2 = float(innov @ Si @ innov)
        if d2 > gate:
            return False, d2
        K = pht @ Si
        ikh = _E - K @ H
        self.P = ikh @ P @ ikh.T + K @ R @ K.T
        self.P = 0.5 * (self.P + self.P.T)
        self.x = self.x + K @ innov
        self.x[IPSI] = wrap(self.x[IPSI])
        self.y, self.S, self.SI, self.K = innov, S, Si, K
        return True, d2


class Estimator:
    """Estimator(params_like=None, initial=None, t_s=None, **overrides)

    initial: a StateEstimate, or a pose (x_m, y_m, psi_rad) with t_s (default 0).
    predict(t_s): advance to time t_s (fuses what the horizon has passed).
    update(record): take a UwbMeasurement / ImuMeasurement / EncoderMeasurement /
      PressureMeasurement (buffered; fused when the horizon reaches its t_s).
    estimate() -> StateEstimate at the last predict time (output predictor).
    covariance: 7x7 covariance at that time (horizon P propagated over the lag).
    horizon() -> (t_h, x, P) of the filter itself (for consistency checks).
    stats: counts (uwb_fused, uwb_rejected, uwb_resets, late, ...).
    reset(state, t_s=None): restart from a StateEstimate or pose.
    """

    def __init__(self, params_like: Any = None, initial: Any = None, t_s: float | None = None,
                 **overrides: Any) -> None:
        self.p = p = resolve(params_like, **overrides)
        self._cg = math.cos(math.radians(p.gamma_deg))
        self._gc = p.g * self._cg
        self._acc_ok = abs(self._cg) >= p.ekf_acc_min_cos
        self._acc_alpha = 1.0 - math.exp(-1.0 / (p.imu_rate_hz * p.ekf_acc_dist_tau_s))
        self._nis_alpha = 1.0 - math.exp(-1.0 / (p.imu_rate_hz * p.ekf_nis_tau_s))
        self._gc_nwin = max(2 * p.ekf_gyro_check_avg + 1, int(round(p.ekf_gyro_check_s * p.imu_rate_hz)))
        # slip prior i(psi) = ekf_slip_mean + ekf_slip_sin cos(gamma) sin(psi)
        self._slip_sin = p.ekf_slip_sin * self._cg
        self.ss = SideslipModel(p, p.ekf_vy_model_gain)
        self.ekf = UnicycleEKF(p.ekf_vy_tau_s, p.ekf_slip_tau_s, self.ss, p.ekf_yaw_bias_tau_s)
        self.reset(initial if initial is not None else (0.0, 0.0, 0.0), t_s)

    # --- state management ----------------------------------------------------------------
    def reset(self, state: Any, t_s: float | None = None) -> None:
        p = self.p
        sp, spsi = p.ekf_init_pos_sigma_m, p.ekf_init_psi_sigma_rad
        if isinstance(state, StateEstimate):
            x0 = [state.x_m, state.y_m, state.psi_rad, state.v_mps, state.psi_dot_rps, 0.0, 0.0, 0.0, 0.0]
            t0 = state.t_s if t_s is None else t_s
            if state.pos_sigma_m > 0.0:
                sp = state.pos_sigma_m
            if state.psi_sigma_rad > 0.0:
                spsi = state.psi_sigma_rad
        else:
            vals = list(state) + [0.0] * (NX - len(state))
            x0 = vals[:NX]
            t0 = 0.0 if t_s is None else t_s
        x0[IPSI] = wrap(x0[IPSI])
        self.ekf.x = np.array(x0, dtype=float)
        self.ekf.P = np.diag([sp ** 2, sp ** 2, spsi ** 2, p.ekf_init_v_sigma_mps ** 2,
                              p.ekf_init_w_sigma_rps ** 2, p.ekf_init_bias_sigma_rps ** 2,
                              p.ekf_vy_sigma_mps ** 2, p.ekf_slip_sigma ** 2,
                              p.ekf_yaw_bias_sigma_rad ** 2])
        self.t_h = float(t0)  # filter (horizon) time
        self.t_now = float(t0)
        self._buf: list[tuple[float, int, Any]] = []
        self._seq = itertools.count()
        self._last = {"uwb": t0, "imu": t0, "enc": t0}
        self._uwb_rej_since: float | None = None
        self._out: StateEstimate | None = None
        self._out_P: np.ndarray | None = None
        self.last_dp_pa = float("nan")
        self.last_dp_t_s = float("nan")
        self._dp_repeat = 0
        self.baro_frozen = False
        self._acc_dev2 = 0.0
        self.heading_nis = 1.0
        self.gyro_fault = False
        self._gc_t: float | None = None  # gyro check: last sample time, window state
        self._gc_n = 0
        self._gc_int = 0.0
        self._gc_s0 = self._gc_s1 = self._gc_r = 0.0
        self._gc_e0 = 0.0
        self.stats = {k: 0 for k in (
            "predict_steps", "uwb_fused", "uwb_rejected", "uwb_resets", "uwb_vel_fused",
            "uwb_vel_rejected", "yaw_fused", "yaw_rejected", "gyro_fused", "acc_fused",
            "acc_rejected", "acc_skipped", "gyro_faults", "enc_fused", "late", "dropped_late", "dropped_overflow")}

    @property
    def x(self) -> np.ndarray:
        return self.ekf.x

    def horizon(self) -> tuple[float, np.ndarray, np.ndarray]:
        return self.t_h, self.ekf.x.copy(), self.ekf.P.copy()

    # --- time ------------------------------------------------------------------------
    def _set_q(self, dt: float) -> None:
        p = self.p
        qw2 = p.ekf_q_yaw_acc_rps2 ** 2
        Q = np.zeros((NX, NX))
        Q[IX, IX] = Q[IY, IY] = p.ekf_q_pos_mps ** 2 * dt
        Q[IPSI, IPSI] = qw2 * dt ** 3 / 3.0 + p.ekf_q_psi_rad_rts ** 2 * dt
        Q[IPSI, IW] = Q[IW, IPSI] = qw2 * dt ** 2 / 2.0
        Q[IW, IW] = qw2 * dt
        Q[IV, IV] = p.ekf_q_accel_mps2 ** 2 * dt
        Q[IB, IB] = p.ekf_q_gyro_bias_rps_rts ** 2 * dt
        Q[IVY, IVY] = self._vy_var() * (1.0 - math.exp(-2.0 * dt / p.ekf_vy_tau_s))
        Q[IS, IS] = p.ekf_slip_sigma ** 2 * (1.0 - math.exp(-2.0 * dt / p.ekf_slip_tau_s))
        Q[IYB, IYB] = p.ekf_yaw_bias_sigma_rad ** 2 * (1.0 - math.exp(-2.0 * dt / p.ekf_yaw_bias_tau_s))
        self.ekf.Q = Q

    def _vy_var(self) -> float:
        """Variance the vy state is driven towards: a floor, plus the sideslip model's error
        in s0 times the yaw rate (vy = s0 psi_dot: an error in s0 matters only in a turn)."""
        p = self.p
        return p.ekf_vy_sigma_mps ** 2 + (p.ekf_vy_s0_sigma_m * self.ekf.x[IW]) ** 2

    def _advance(self, t: float) -> None:
        dt = t - self.t_h
        if dt <= 0.0:
            return
        n = max(1, math.ceil(dt / self.p.ekf_max_dt_s - 1e-9))
        h = dt / n
        self._set_q(h)
        for _ in range(n):
            self.ekf.predict(h)
        self.stats["predict_steps"] += n
        self.t_h = t

    def predict(self, t_s: float) -> None:
        if t_s > self.t_now:
            self.t_now = t_s
        t_h = self.t_now - self.p.ekf_delay_s
        buf = self._buf
        i = 0
        while i < len(buf) and buf[i][0] <= t_h:
            t_m, _, m = buf[i]
            self._advance(t_m)
            self._fuse(m)
            i += 1
        if i:
            del buf[:i]
        self._advance(t_h)
        self._out = None

    def update(self, m: Any) -> None:
        if not isinstance(m, _KINDS):
            raise TypeError(f"estimator cannot use a {type(m).__name__}")
        t = m.t_s
        self._out = None
        if t < self.t_h:
            if self.t_h - t > self.p.ekf_late_max_s:
                self.stats["dropped_late"] += 1
                return
            self.stats["late"] += 1
            self._fuse(m)
            return
        bisect.insort(self._buf, (t, next(self._seq), m))
        if len(self._buf) > self.p.ekf_buffer_len:
            t0, _, m0 = self._buf.pop(0)
            self.stats["dropped_overflow"] += 1

    # --- fusion --------------------------------------------------------------------------
    def _fuse(self, m: Any) -> None:
        if isinstance(m, ImuMeasurement):
            self._fuse_imu(m)
        elif isinstance(m, EncoderMeasurement):
            self._fuse_enc(m)
        elif isinstance(m, UwbMeasurement):
            self._fuse_uwb(m)
        elif isinstance(m, PressureMeasurement):
            self._take_pressure(m)
        else:
            raise TypeError(f"estimator cannot use a {type(m).__name__}")

    def _fuse_uwb(self, m: UwbMeasurement) -> None:
        p, ekf, st = self.p, self.ekf, self.stats
        sig = p.ekf_uwb_sigma_m
        if m.sigma_m == m.sigma_m and m.sigma_m > sig:
            sig = m.sigma_m
        sig = max(sig, p.ekf_uwb_sigma_floor_m)
        r = sig * sig
        R = np.array([[r, 0.0], [0.0, r]])
        innov = np.array([m.x_m - ekf.x[IX], m.y_m - ekf.x[IY]])
        ok, _ = ekf.fuse_vector(_H_POS, innov, R, p.ekf_uwb_gate_chi2)
        if ok:
            st["uwb_fused"] += 1
            self._last["uwb"] = max(self._last["uwb"], m.t_s)
            self._uwb_rej_since = None
        else:
            st["uwb_rejected"] += 1
            if self._uwb_rej_since is None:
                self._uwb_rej_since = m.t_s
            elif m.t_s - self._uwb_rej_since >= p.ekf_uwb_reset_s:
                # the filter has left the measurements behind: trust them again
                P = ekf.P
                P[:2, :] = 0.0
                P[:, :2] = 0.0
                P[0, 0] = P[1, 1] = r
                ekf.x[IX], ekf.x[IY] = m.x_m, m.y_m
                st["uwb_resets"] += 1
                self._uwb_rej_since = None
                self._last["uwb"] = max(self._last["uwb"], m.t_s)
            return
        if p.ekf_uwb_use_vel and m.vx_mps == m.vx_mps and m.vy_mps == m.vy_mps:
            rv = p.ekf_uwb_vel_sigma_mps ** 2
            z = np.array([m.vx_mps, m.vy_mps])
            ok, _ = ekf.fuse_vector(jacobian_uwb_vel(ekf.x), z - h_uwb_vel(ekf.x),
                                    np.array([[rv, 0.0], [0.0, rv]]), p.ekf_uwb_gate_chi2)
            st["uwb_vel_fused" if ok else "uwb_vel_rejected"] += 1

    def _fuse_imu(self, m: ImuMeasurement) -> None:
        p, ekf, st = self.p, self.ekf, self.stats
        self._last["imu"] = max(self._last["imu"], m.t_s)
        # gyro rate first: it is the best-known and carries the bias
        ekf.fuse_scalar(_H_GYRO, m.yaw_rate_rps - ekf.x[IW] - ekf.x[IB], p.ekf_gyro_sigma_rps ** 2, math.inf)
        st["gyro_fused"] += 1
        if m.yaw_rad == m.yaw_rad:
            ok, _ = ekf.fuse_scalar(_H_YAW, wrap(m.yaw_rad - ekf.x[IPSI] - ekf.x[IYB]),
                                    p.ekf_yaw_sigma_rad ** 2, p.ekf_yaw_gate_chi2)
            st["yaw_fused" if ok else "yaw_rejected"] += 1
        if not self._acc_ok:
            st["acc_skipped"] += 1
            return
        v, w = ekf.x[IV], ekf.x[IW]
        vy = ekf.x[IVY] + self.ss.vy(ekf.x[IPSI], v, w)
        fx, fy = m.accel_x_mps2 + vy * w, m.accel_y_mps2 - v * w
        gc = abs(self._gc)
        dev = math.hypot(fx, fy) - gc
        # The unmodelled acceleration (track chatter, v_dot, vy_dot) shows in the magnitude;
        # its part across gravity, which tilts the heading, is of the same order: track its
        # level and add it to the noise (ekf_acc_dist_gain, correlation included).
        self._acc_dev2 += self._acc_alpha * (dev * dev - self._acc_dev2)
        if abs(dev) > p.ekf_acc_mag_tol * gc:
            st["acc_skipped"] += 1
            return
        psi_a = math.atan2(fx, fy) if self._gc > 0 else math.atan2(-fx, -fy)
        ra = (p.ekf_acc_sigma_mps2 ** 2 + p.ekf_acc_dist_gain * self._acc_dev2) / (gc * gc)
        ok, d2 = ekf.fuse_scalar(_H_PSI, wrap(psi_a - ekf.x[IPSI]), ra, p.ekf_acc_gate_chi2)
        st["acc_fused" if ok else "acc_rejected"] += 1
        # heading consistency monitor: running mean of the normalised squared innovation
        # (1 when the filter's heading agrees with gravity as its covariance says)
        self.heading_nis += self._nis_alpha * (min(d2, 100.0) - self.heading_nis)
        self._gyro_check(m.t_s, m.yaw_rate_rps, psi_a, ra)

    def _gyro_check(self, t: float, rate: float, psi_a: float, ra: float) -> None:
        """Gyro consistency check (windows of ekf_gyro_check_s): the heading integrated from
        the bias-corrected gyro against the heading from gravity, each averaged over the
        first and last ekf_gyro_check_avg samples of the window. A drift beyond
        ekf_gyro_check_sigma of what the filter expects (its bias sigma over the window, the
        gravity heading's noise averaged, x ekf_gyro_check_corr for its correlation) and
        beyond ekf_gyro_check_rad is a bias the filter does not know (a step): health DEGRADED
        ('gyro') until a window passes; the bias is reset by the drift rate and its covariance
        opened by as much, so the filter follows in seconds instead of minutes."""
        p = self.p
        if self._gc_t is None:
            self._gc_t = t
            return
        self._gc_int += (rate - self.ekf.x[IB]) * (t - self._gc_t)
        self._gc_t = t
        e = wrap(psi_a - self._gc_int - self._gc_e0)
        n_win = self._gc_nwin
        na = p.ekf_gyro_check_avg
        k = self._gc_n
        if k == 0:
            self._gc_e0 = psi_a - self._gc_int
            e = 0.0
        if k < na:
            self._gc_s0 += e
            self._gc_r += ra
        elif k >= n_win - na:
            self._gc_s1 += e
            self._gc_r += ra
        self._gc_n = k + 1
        if self._gc_n < n_win:
            return
        drift = (self._gc_s1 - self._gc_s0) / na
        span = (n_win - na) / p.imu_rate_hz
        var = self.ekf.P[IB, IB] * span * span + p.ekf_gyro_check_corr * self._gc_r / (na * na)
        self._gc_r = 0.0
        self.gyro_fault = abs(drift) > max(p.ekf_gyro_check_rad, p.ekf_gyro_check_sigma * math.sqrt(var))
        if self.gyro_fault:
            # the drift is a direct measurement of the bias error: reset the bias by it (as
            # PX4 resets a state on an innovation-check failure) and open its covariance by
            # as much, so the filter takes over from there
            self.stats["gyro_faults"] += 1
            db = -drift / span
            self.ekf.x[IB] += db
            self.ekf.x[IW] -= db
            self.ekf.P[IB, IB] += db * db
        self._gc_n = 0
        self._gc_s0 = self._gc_s1 = 0.0

    def _enc_speed(self, m: EncoderMeasurement) -> float:
        """The track speed the encoders report (calibrated by ekf_enc_scale)."""
        return self.p.ekf_enc_scale * self.p.r * 0.5 * (m.omega1_rps + m.omega2_rps)

    def track_ratio(self, x: np.ndarray | None = None) -> float:
        """Track speed / ground speed, 1 + i: the slip prior at the heading plus the state."""
        x = self.ekf.x if x is None else x
        return 1.0 + self.p.ekf_slip_mean + self._slip_sin * math.sin(x[IPSI]) + x[IS]

    def _fuse_enc(self, m: EncoderMeasurement) -> None:
        p, ekf = self.p, self.ekf
        self._last["enc"] = max(self._last["enc"], m.t_s)
        z = self._enc_speed(m)
        x = ekf.x
        k, v = self.track_ratio(x), x[IV]
        h = np.zeros(NX)
        h[IV], h[IS] = k, v
        h[IPSI] = v * self._slip_sin * math.cos(x[IPSI])
        r = (p.ekf_enc_scale * p.ekf_enc_sigma_mps) ** 2 + (p.ekf_enc_slip_frac * z) ** 2
        ekf.fuse_scalar(h, z - k * v, r, math.inf)
        self.stats["enc_fused"] += 1

    def _take_pressure(self, m: PressureMeasurement) -> None:
        if m.dp_pa == self.last_dp_pa:
            self._dp_repeat += 1
        else:
            self._dp_repeat = 0
        self.baro_frozen = self._dp_repeat + 1 >= self.p.ekf_baro_freeze_n
        self.last_dp_pa, self.last_dp_t_s = m.dp_pa, m.t_s
        if not self.baro_frozen:
            self.ss.set_pressure(m.dp_pa)

    # --- output --------------------------------------------------------------------------
    def health(self) -> tuple[Health, tuple[str, ...]]:
        p, t = self.p, self.t_h
        P = self.ekf.P
        if max(P[IX, IX], P[IY, IY]) > p.ekf_fail_pos_sigma_m ** 2 or P[IPSI, IPSI] > p.ekf_fail_psi_sigma_rad ** 2:
            return Health.FAILED, ("covariance",)
        why = tuple(k for k, tmo in (("uwb", p.ekf_uwb_timeout_s), ("imu", p.ekf_imu_timeout_s),
                                     ("enc", p.ekf_enc_timeout_s)) if t - self._last[k] > tmo)
        if self.heading_nis > p.ekf_nis_warn:
            why += ("heading",)
        if self.gyro_fault:
            why += ("gyro",)
        if self.baro_frozen:
            why += ("baro",)
        return (Health.DEGRADED, why) if why else (Health.OK, ())

    def _output(self) -> None:
        """Carry the horizon state to t_now through the buffered gyro and encoder samples
        (speed = encoder track speed / (1 + slip), lateral speed = vy state + sideslip
        model, decaying as in the filter)."""
        x = self.ekf.x
        X, Y, psi, v, w, b, dvy = (float(a) for a in x[:IS])
        slip = 1.0 + self.p.ekf_slip_mean + float(x[IS])
        ss = self.ss
        t = self.t_h
        t_end = self.t_now
        vy = dvy + ss.vy(psi, v, w)
        for t_m, _, m in self._buf:
            if t_m > t_end:
                break
            dt = t_m - t
            if dt > 0.0:
                X, Y, psi = _advance_pose(X, Y, psi, v, vy, w, dt)
                t = t_m
            if type(m) is ImuMeasurement:
                w = m.yaw_rate_rps - b
            elif type(m) is EncoderMeasurement:
                v = self._enc_speed(m) / (slip + self._slip_sin * math.sin(psi))
            else:
                continue
            vy = dvy + ss.vy(psi, v, w)
        dt = t_end - t
        if dt > 0.0:
            X, Y, psi = _advance_pose(X, Y, psi, v, vy, w, dt)
        lag = t_end - self.t_h
        self._out_P = self._output_cov(lag) if lag > 0.0 else self.ekf.P.copy()
        P = self._out_P
        health, _ = self.health()
        self._out = StateEstimate(t_end, X, Y, wrap(psi), v, w, health,
                                  math.sqrt(0.5 * (P[IX, IX] + P[IY, IY])), math.sqrt(P[IPSI, IPSI]),
                                  vy)

    def _output_cov(self, lag: float) -> np.ndarray:
        """Covariance of the output predictor's state after ``lag`` s. The predictor runs
        on the measured yaw rate (gyro - b) and speed (encoders / (1 + slip)), not on the
        filter's w and v, so its heading error grows with the bias error and the gyro
        noise, its along-track error with the slip error and the encoder noise; vy and
        the position noise evolve as in the filter."""
        p, x = self.p, self.ekf.x
        F = jacobian_f(x, lag, p.ekf_vy_tau_s, p.ekf_slip_tau_s, self.ss, p.ekf_yaw_bias_tau_s)
        k = self.track_ratio(x)
        v = x[IV]
        for row in (IX, IY):
            F[row, IB] = -F[row, IW]
            F[row, IW] = 0.0
            F[row, IS] = -F[row, IV] * v / k
            F[row, IV] = 0.0
        F[IPSI, IW], F[IPSI, IB] = 0.0, -lag
        F[IW, :] = 0.0  # w, v: the last samples, not the filter's
        F[IV, :] = 0.0
        F[IV, IS] = -v / k
        F[IW, IB] = -1.0
        Q = np.zeros((NX, NX))
        t_imu, t_enc = 1.0 / p.imu_rate_hz, 1.0 / p.enc_rate_hz
        rv = p.ekf_enc_sigma_mps ** 2 + (p.ekf_enc_slip_frac * v) ** 2
        Q[IX, IX] = Q[IY, IY] = p.ekf_q_pos_mps ** 2 * lag + rv * t_enc * lag
        Q[IPSI, IPSI] = p.ekf_gyro_sigma_rps ** 2 * t_imu * lag
        Q[IW, IW] = p.ekf_gyro_sigma_rps ** 2
        Q[IV, IV] = rv
        Q[IVY, IVY] = self._vy_var() * (1.0 - math.exp(-2.0 * lag / p.ekf_vy_tau_s))
        Q[IS, IS] = p.ekf_slip_sigma ** 2 * (1.0 - math.exp(-2.0 * lag / p.ekf_slip_tau_s))
        Q[IB, IB] = p.ekf_q_gyro_bias_rps_rts ** 2 * lag
        Q[IYB, IYB] = p.ekf_yaw_bias_sigma_rad ** 2 * (1.0 - math.exp(-2.0 * lag / p.ekf_yaw_bias_tau_s))
        P = F @ self.ekf.P @ F.T + Q
        return 0.5 * (P + P.T)

    def estimate(self) -> StateEstimate:
        if self._out is None:
            self._output()
        return self._out

    @property
    def covariance(self) -> np.ndarray:
        if self._out is None:
            self._output()
        return self._out_P.copy()
