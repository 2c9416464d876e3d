"""The process model: the state layout, x' = f(x, dt), its Jacobian F and the process noise Q.

State x = [X, Y, psi, v, psi_dot, b_g, vy, slip, b_yaw] (NX = 9): wall-frame position (m),
heading (rad, X to body x, CCW), forward ground speed (m/s), yaw rate (rad/s), gyro bias
(rad/s), lateral speed beyond the sideslip model (m/s), track slip beyond its prior (-) and
the IMU yaw's slow error (rad).

Why these states (measured in closed loop against sitl/plant.py, where FLCT manoeuvres far
harder than a kinematic test): the encoders read the track speed, 3-20% above the ground
speed and varying with heading, which without a slip state biases the position along track;
a skid turn moves sideways (vy) well beyond white noise; the IMU yaw's slow error, fused as
white noise, pulls the heading wherever gravity is weighted down.

- slip: the encoders read z = (1 + i) v, i = ekf_slip_mean + ekf_slip_sin cos(gamma) sin(psi)
  + slip (Wong's law: slip grows with the traction, gravity along the track in the sin term;
  the plant gives i ~ 0.03 + 0.08 sin(psi) in a turn, ~0.005 on the line), the state a
  Gauss-Markov process (ekf_slip_sigma, ekf_slip_tau_s). Observable from UWB while moving.
- vy: a skid-steered track turns about a shifted centre, vy = s0 psi_dot. SideslipModel
  (estimator/sideslip.py) gives s0 from the friction balance at the gauge's pressure; the
  state is the rest, Gauss-Markov with a variance that grows with the turn
  (ekf_vy_sigma_mps floor, plus ekf_vy_s0_sigma_m x psi_dot): an error in s0 matters only
  while turning.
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

Q is built entry by entry here rather than with filterpy.common.Q_continuous_white_noise:
that gives the same (psi, psi_dot) block (to the last bit at 99% of step lengths, 1 ulp
off at the rest: it multiplies in another order), but costs 65-95 us a call against 1-2.5
us for the whole Q (``bench/bench_ekf.py --filterpy``), and Q is rebuilt before every fused
measurement, 2-3 times a 100 Hz tick.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from common.jit import HAVE_NUMBA, njit
from estimator.sideslip import SideslipModel, grad_of, vy_of
# numba's disk cache (cache=True) is checked against this file only, not the functions it
# inlines from others: a change to estimator/sideslip.py's vy_of or grad_of (the given s0,
# 2026-12-17) must come with a change here, or a checkout keeps running the old kernels.

NX = 9
IX, IY, IPSI, IV, IW, IB, IVY, IS, IYB = range(NX)
_TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always")
def advance_pose(X, Y, psi, v, vy, w, dt):
    """The pose moved by (v, vy, w) over dt at the mid-step heading."""
    pm = psi + 0.5 * w * dt
    c, s = math.cos(pm), math.sin(pm)
    return X + (v * c - vy * s) * dt, Y + (v * s + vy * c) * dt, psi + w * dt


def f_state(x: np.ndarray, dt: float, vy_tau_s: float = 10.0, slip_tau_s: float = 5.0,
            ss: SideslipModel | None = None, yb_tau_s: float = 60.0) -> np.ndarray:
    """The process model x' = f(x, dt); ss adds the modelled sideslip to the vy state. The
    state the filter propagates (``predict_state``, F left aside)."""
    return predict_state(x, dt, vy_tau_s, slip_tau_s, ss, yb_tau_s)[0]


def jacobian_f(x: np.ndarray, dt: float, vy_tau_s: float = 10.0, slip_tau_s: float = 5.0,
               ss: SideslipModel | None = None, yb_tau_s: float = 60.0) -> np.ndarray:
    """F = df/dx at x."""
    return predict_state(x, dt, vy_tau_s, slip_tau_s, ss, yb_tau_s, with_f=False)[1]


# The model's kernels (numba; ``predict_state`` and ``output_jacobian`` call them): scalar
# arithmetic and one F, where the Python forms spent their time in the interpreter and in
# ~20 single-entry writes. The same IEEE operations in the same order (no fastmath; cos,
# sin, exp and tanh the C library's, as Python's math; no ``**``: libm's pow(x, 2) is not
# always x * x) so the same numbers to the bit (tests/test_ekf_speed_equivalence.py against
# the forms they replace). Measured (timeit, sideslip model on, this 2-core box):
# predict_state 5.2 -> 2.1 us, output_jacobian 4.4 -> 1.6 us; predict_state runs 1.3 times a
# 100 Hz tick, output_jacobian once.
SS_OFF = (0.0, 0.0, 0.0, 1.0, 0.0)  # SideslipModel.k of no model: vy_of, grad_of give 0
_EYE = np.eye(NX)
_OUT_F = np.eye(NX)  # output_jacobian_kernel's fixed entries
_OUT_F[IW, IW] = _OUT_F[IV, IV] = 0.0
_OUT_F[IW, IB] = -1.0


@njit(cache=True, inline="always")
def _pose_rows(psi, v, w, vy, dt, k):
    """(dX', dY') over dt and the X', Y' rows of F (d/d psi, v, w, vy); vy the total lateral
    speed (state + model) at (psi, v, w), k the sideslip model's constants."""
    pm = psi + 0.5 * w * dt
    c, s = math.cos(pm), math.sin(pm)
    vc_s = v * c - vy * s
    vs_c = v * s + vy * c
    dxp = -vs_c * dt  # dX'/dpsi_m
    dyp = vc_s * dt  # dY'/dpsi_m
    x_psi, x_v, x_w, x_vy = dxp, dt * c, dxp * 0.5 * dt, -dt * s
    y_psi, y_v, y_w, y_vy = dyp, dt * s, dyp * 0.5 * dt, dt * c
    if k[0] != 0.0:
        g_psi, g_v, g_w = grad_of(k, psi, v, w)
        a = -dt * s
        x_psi, x_v, x_w = x_psi + a * g_psi, x_v + a * g_v, x_w + a * g_w
        a = dt * c
        y_psi, y_v, y_w = y_psi + a * g_psi, y_v + a * g_v, y_w + a * g_w
    return vc_s * dt, vs_c * dt, (x_psi, x_v, x_w, x_vy), (y_psi, y_v, y_w, y_vy)


@njit(cache=True)
def predict_kernel(x, dt, vy_tau_s, slip_tau_s, yb_tau_s, k, has_ss, wrap):
    """(f(x, dt), F at x); wrap: the heading of f wrapped to [-pi, pi) (common.angles.wrap_pi)."""
    psi, v, w, vy, s_, yb = x[IPSI], x[IV], x[IW], x[IVY], x[IS], x[IYB]
    vy_m = vy + vy_of(k, psi, v, w) if has_ss else vy
    dX, dY, rx, ry = _pose_rows(psi, v, w, vy_m, dt, k)
    e_vy, e_s, e_yb = math.exp(-dt / vy_tau_s), math.exp(-dt / slip_tau_s), math.exp(-dt / yb_tau_s)
    F = _EYE.copy()  # a copy of a template: 0.3 us against np.eye's 1.4 in plain Python
    F[IX, IPSI], F[IX, IV], F[IX, IW], F[IX, IVY] = rx[0], rx[1], rx[2], rx[3]
    F[IY, IPSI], F[IY, IV], F[IY, IW], F[IY, IVY] = ry[0], ry[1], ry[2], ry[3]
    F[IPSI, IW] = dt
    F[IVY, IVY] = e_vy
    F[IS, IS] = e_s
    F[IYB, IYB] = e_yb
    out = np.empty(NX)
    out[:] = x  # x an array, or (plain Python, no numba) a list of its floats
    out[IX] += dX
    out[IY] += dY
    psi_n = psi + w * dt
    out[IPSI] = (psi_n + math.pi) % _TWO_PI - math.pi if wrap else psi_n
    out[IVY] = vy * e_vy
    out[IS] = s_ * e_s
    out[IYB] = yb * e_yb
    return out, F


if not HAVE_NUMBA:  # plain Python (common/jit.py): the state as a list of floats, faster than numpy scalars
    _predict_floats = predict_kernel

    def predict_kernel(x, *rest):  # noqa: F811
        return _predict_floats(x.tolist(), *rest)


def predict_state(x: np.ndarray, dt: float, vy_tau_s: float = 10.0, slip_tau_s: float = 5.0,
                  ss: SideslipModel | None = None, yb_tau_s: float = 60.0,
                  with_f: bool = True) -> tuple[np.ndarray | None, np.ndarray]:
    """(f(x, dt), F at x) in one pass, the model of the module docstring (with_f False:
    (None, F)); ``f_state`` and ``jacobian_f`` are its two halves. One sideslip evaluation
    and one cos/sin for both (the kernel ``predict_kernel``)."""
    out, F = predict_kernel(x, float(dt), vy_tau_s, slip_tau_s, yb_tau_s, SS_OFF if ss is None else ss.k,
                            ss is not None, False)
    return (out if with_f else None), F


@njit(cache=True)
def output_jacobian_kernel(x, lag, k, vy_tau_s, slip_tau_s, yb_tau_s, ss_k, has_ss):
    """``output_jacobian``'s kernel."""
    psi, v, w, vy = x[IPSI], x[IV], x[IW], x[IVY]
    if has_ss:
        vy = vy + vy_of(ss_k, psi, v, w)
    rx, ry = _pose_rows(psi, v, w, vy, lag, ss_k)[2:]
    F = _OUT_F.copy()  # the filter's F with the w, v columns moved to b and slip, their rows replaced
    F[IX, IPSI], F[IX, IB], F[IX, IVY], F[IX, IS] = rx[0], -rx[2], rx[3], -rx[1] * v / k
    F[IY, IPSI], F[IY, IB], F[IY, IVY], F[IY, IS] = ry[0], -ry[2], ry[3], -ry[1] * v / k
    F[IPSI, IB] = -lag
    F[IV, IS] = -v / k
    F[IVY, IVY] = math.exp(-lag / vy_tau_s)
    F[IS, IS] = math.exp(-lag / slip_tau_s)
    F[IYB, IYB] = math.exp(-lag / yb_tau_s)
    return F


if not HAVE_NUMBA:  # plain Python, as predict_kernel
    _jacobian_floats = output_jacobian_kernel

    def output_jacobian_kernel(x, *rest):  # noqa: F811
        return _jacobian_floats(x.tolist(), *rest)


def output_jacobian(x: np.ndarray, lag: float, k: float, vy_tau_s: float, slip_tau_s: float,
                    ss: SideslipModel | None, yb_tau_s: float) -> np.ndarray:
    """F of the output predictor's state ``lag`` after the horizon x; k the track ratio at
    x. The output predictor's Jacobian (estimator/output.py): the filter's F over the lag
    with the rates taken from the samples (w = gyro - b, v = encoders / (1 + slip)); the rows
    of w and v are the samples' dependence on b and slip. The same numbers as the filter's F
    (predict_state) edited entry by entry, in one pass."""
    return output_jacobian_kernel(x, float(lag), float(k), vy_tau_s, slip_tau_s, yb_tau_s,
                            SS_OFF if ss is None else ss.k, ss is not None)


def vy_variance(p: Any, w: float) -> float:
    """Variance the vy state is driven towards: a floor, plus the sideslip model's error
    in s0 times the yaw rate w (vy = s0 psi_dot: an error in s0 matters only in a turn)."""
    return p.ekf_vy_sigma_mps ** 2 + (p.ekf_vy_s0_sigma_m * w) ** 2


# The noise kernels take the parameters as one tuple of squares and time constants
# (``noise_constants``, computed once per Params: the Params a filter runs on do not change);
# the powers of dt stay Python's (libm's pow) and go in as values. The same operations in
# the same order as the Python forms they replace (tests/test_ekf_speed_equivalence.py).
# Measured (timeit, this 2-core box): process_noise 2.4 -> 1.5 us, 1.3 calls a tick.
_NOISE_MEMO: list = [None, None]  # (Params, its constants): one slot, a run has one Params


def noise_constants(p: Any) -> tuple[float, ...]:
    """(q_pos^2, q_psi^2, q_yaw_acc^2, q_accel^2, q_gyro_bias^2, vy_tau, slip_sigma^2,
    slip_tau, yaw_bias_sigma^2, yaw_bias_tau, gyro_sigma^2, 1 / imu_rate, 1 / enc_rate,
    enc_sigma^2, enc_slip_frac) of p."""
    if _NOISE_MEMO[0] is not p:
        _NOISE_MEMO[1] = (p.ekf_q_pos_mps ** 2, p.ekf_q_psi_rad_rts ** 2, p.ekf_q_yaw_acc_rps2 ** 2,
                          p.ekf_q_accel_mps2 ** 2, p.ekf_q_gyro_bias_rps_rts ** 2, float(p.ekf_vy_tau_s),
                          p.ekf_slip_sigma ** 2, float(p.ekf_slip_tau_s), p.ekf_yaw_bias_sigma_rad ** 2,
                          float(p.ekf_yaw_bias_tau_s), p.ekf_gyro_sigma_rps ** 2, 1.0 / p.imu_rate_hz,
                          1.0 / p.enc_rate_hz, p.ekf_enc_sigma_mps ** 2, float(p.ekf_enc_slip_frac))
        _NOISE_MEMO[0] = p
    return _NOISE_MEMO[1]


@njit(cache=True, inline="always")
def slow_noise(dt, vy_var, c):
    """The noise over dt of the states the filter and the output predictor propagate alike:
    the gyro bias random walk and the Gauss-Markov vy, slip and b_yaw (c: noise_constants)."""
    return (c[4] * dt, vy_var * (1.0 - math.exp(-2.0 * dt / c[5])), c[6] * (1.0 - math.exp(-2.0 * dt / c[7])),
            c[8] * (1.0 - math.exp(-2.0 * dt / c[9])))


def slow_state_noise(Q: np.ndarray, p: Any, dt: float, vy_var: float) -> None:
    """Set in Q the noise over dt of the states the filter and the output predictor
    propagate alike (``slow_noise``)."""
    Q[IB, IB], Q[IVY, IVY], Q[IS, IS], Q[IYB, IYB] = slow_noise.py_func(dt, vy_var, noise_constants(p))


@njit(cache=True)
def _process_noise(dt, dt2, dt3, vy_var, c):
    Q = np.zeros((NX, NX))
    Q[IX, IX] = Q[IY, IY] = c[0] * dt
    Q[IPSI, IPSI] = c[2] * dt3 / 3.0 + c[1] * dt
    Q[IPSI, IW] = Q[IW, IPSI] = c[2] * dt2 / 2.0
    Q[IW, IW] = c[2] * dt
    Q[IV, IV] = c[3] * dt
    Q[IB, IB], Q[IVY, IVY], Q[IS, IS], Q[IYB, IYB] = slow_noise(dt, vy_var, c)
    return Q


def process_noise(p: Any, dt: float, vy_var: float) -> np.ndarray:
    """Q over one prediction step of dt; vy_var from ``vy_variance``."""
    return _process_noise(float(dt), float(dt ** 2), float(dt ** 3), float(vy_var), noise_constants(p))
