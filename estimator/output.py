"""The output predictor: the filter's horizon state carried to the present.

The horizon state is integrated to t through the buffered gyro and encoder samples
(yaw rate = gyro - bias, speed = encoders / (1 + slip), lateral speed = vy state + sideslip
model). Its covariance is the horizon P propagated with the predictor's own inputs: the
heading error grows from the bias error and the gyro noise, not from the filter's yaw-rate
uncertainty and heading random walk (those would make the output heading sigma 3x too
large).

The propagation F P F^T + Q is written out rather than called as filterpy.kalman.predict(x,
P, F, Q), which gives the same P to the bit but also forms F x (unused: the state is carried
by the nonlinear model above): 3.5-4.9 us against 7.8-10.9 us (``bench/bench_ekf.py
--filterpy``), once per estimate.
"""

from __future__ import annotations

import math
from typing import Any, Iterable

import numpy as np

from common.messages import EncoderMeasurement, ImuMeasurement
from estimator.aid_sources.encoders import EncoderAiding
from estimator.jit import HAVE_NUMBA, njit
from estimator.process import (IB, IPSI, IS, IV, IVY, IW, IX, IY, IYB, NX, advance_pose, noise_constants,
                               output_jacobian, predict_state, process_noise, slow_noise)
from estimator.sideslip import SideslipModel


def carry_state(x: np.ndarray, t_h: float, t_end: float, records: Iterable[tuple[float, int, Any]],
                ss: SideslipModel, enc: EncoderAiding, slip_mean: float,
                use_gyro: bool = True,
                gyro_gate: float = math.inf) -> tuple[float, float, float, float, float, float]:
    """(X, Y, psi, v, w, vy) at t_end from the horizon state x at t_h, integrated through the
    buffered records (time-ordered) up to t_end. use_gyro False (the gyro is out): the yaw
    rate stays the filter's; so it does for a gyro sample further than gyro_gate from the
    filter's yaw rate (a gyro failing: the gross check needs a few samples to say so, and the
    output must not turn by them meanwhile).

    The loop runs over the ~20 buffered records of every tick: process.advance_pose is
    written out in it, the lookups bound once, and the lateral speed evaluated only when the
    pose is advanced (records sharing a time stamp changed v or w: one sideslip evaluation
    instead of one per record; psi does not change between them, so the same numbers)."""
    X, Y, psi, v, w, b, dvy = x[:IS].tolist()
    w_h = w
    slip = 1.0 + slip_mean + float(x[IS])
    t = t_h
    ss_vy, speed, slip_sin = ss.vy, enc.speed, enc.slip_sin
    cos, sin = math.cos, math.sin
    vy = dvy + ss_vy(psi, v, w)
    stale = False  # v or w changed since vy was evaluated
    for t_m, _, m in records:
        if t_m > t_end:
            break
        dt = t_m - t
        if dt > 0.0:  # advance_pose
            if stale:
                vy = dvy + ss_vy(psi, v, w)
                stale = False
            pm = psi + 0.5 * w * dt
            c, s = cos(pm), sin(pm)
            X, Y, psi = X + (v * c - vy * s) * dt, Y + (v * s + vy * c) * dt, psi + w * dt
            t = t_m
        kind = type(m)
        if kind is ImuMeasurement:
            if not use_gyro or abs(m.yaw_rate_rps - b - w_h) > gyro_gate:
                continue
            w = m.yaw_rate_rps - b
        elif kind is EncoderMeasurement:
            v = speed(m) / (slip + slip_sin * sin(psi))
        else:
            continue
        stale = True
    if stale:
        vy = dvy + ss_vy(psi, v, w)
    dt = t_end - t
    if dt > 0.0:
        X, Y, psi = advance_pose(X, Y, psi, v, vy, w, dt)
    return X, Y, psi, v, w, vy


def output_covariance(p: Any, x: np.ndarray, P: np.ndarray, ss: SideslipModel, k: float,
                      lag: float, vy_var: float, use_gyro: bool = True) -> np.ndarray:
    """Covariance of the output predictor's state ``lag`` s after the horizon (x, P); k is
    the track ratio 1 + i at x, vy_var the vy state's driving variance. The predictor runs
    on the measured yaw rate (gyro - b) and speed (encoders / (1 + slip)), not on the
    filter's w and v, so its heading error grows with the bias error and the gyro noise,
    its along-track error with the slip error and the encoder noise; vy and the position
    noise evolve as in the filter. use_gyro False (the gyro is out): the filter's own
    prediction over the lag."""
    if not use_gyro:
        F = predict_state(x, lag, p.ekf_vy_tau_s, p.ekf_slip_tau_s, ss, p.ekf_yaw_bias_tau_s, with_f=False)[1]
        P = F.dot(P).dot(F.T) + process_noise(p, lag, vy_var)
        return 0.5 * (P + P.T)
    F = output_jacobian(x, lag, k, p.ekf_vy_tau_s, p.ekf_slip_tau_s, ss, p.ekf_yaw_bias_tau_s)
    c = noise_constants(p)
    v = x.item(IV)
    rv = c[13] + (c[14] * v) ** 2  # ekf_enc_sigma_mps^2 + (ekf_enc_slip_frac v)^2 (libm's pow)
    return _close(F.dot(P).dot(F.T), float(lag), rv, float(vy_var), c)  # ndarray.dot: @'s BLAS call, half its overhead


# The predictor's noise added to F P F^T and the sum symmetrised, in one kernel: the numpy
# form (np.zeros, nine entries, P += Q, P + P.T, *= 0.5) cost 5-6 us of output_covariance's
# 12.4 us, once a tick; the whole is now 5.4 us (timeit, this 2-core box). The same
# operations, entry by entry, as P += Q; A = P + P.T; A *= 0.5 with Q diagonal: the same
# numbers to the bit (tests/test_ekf_speed_equivalence.py).
@njit(cache=True, inline="always")
def _out_noise(lag, rv, vy_var, c):
    """The diagonal of the output predictor's noise over lag (c: noise_constants)."""
    q = np.zeros(NX)
    q[IX] = q[IY] = c[0] * lag + rv * c[12] * lag
    q[IPSI] = c[10] * c[11] * lag
    q[IW] = c[10]
    q[IV] = rv
    q[IB], q[IVY], q[IS], q[IYB] = slow_noise(lag, vy_var, c)
    return q


@njit(cache=True)
def _close(A, lag, rv, vy_var, c):
    """sym(A + Q) with Q the output predictor's noise over lag."""
    q = _out_noise(lag, rv, vy_var, c)
    out = np.empty((NX, NX))
    for i in range(NX):
        for j in range(NX):
            a = A[i, j] + (q[i] if i == j else 0.0)
            b = A[j, i] + (q[j] if i == j else 0.0)
            out[i, j] = (a + b) * 0.5
    return out


if not HAVE_NUMBA:  # the numpy form (estimator/jit.py)
    def _close(A, lag, rv, vy_var, c):  # noqa: F811
        A += np.diag(_out_noise(lag, rv, vy_var, c))
        P = A + A.T
        P *= 0.5
        return P
