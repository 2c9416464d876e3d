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
from estimator.process import (IB, IPSI, IS, IV, IW, IX, IY, NX, advance_pose, jacobian_f,
                               process_noise, slow_state_noise)
from estimator.sideslip import SideslipModel


def carry_state(x: np.ndarray, t_h: float, t_end: float, records: Iterable[tuple[float, int, Any]],
                ss: SideslipModel, enc: EncoderAiding, slip_mean: float,
                use_gyro: bool = True,
                gyro_gate: float = math.inf) -> tuple[float, float, float, float, float, float]:
    """(X, Y, psi, v, w, vy) at t_end from the horizon state x at t_h, integrated through the
    buffered records (time-ordered) up to t_end. use_gyro False (the gyro is out): the yaw
    rate stays the filter's; so it does for a gyro sample further than gyro_gate from the
    filter's yaw rate (a gyro failing: the gross check needs a few samples to say so, and the
    output must not turn by them meanwhile)."""
    X, Y, psi, v, w, b, dvy = (float(a) for a in x[:IS])
    w_h = w
    slip = 1.0 + slip_mean + float(x[IS])
    t = t_h
    vy = dvy + ss.vy(psi, v, w)
    for t_m, _, m in records:
        if t_m > t_end:
            break
        dt = t_m - t
        if dt > 0.0:
            X, Y, psi = advance_pose(X, Y, psi, v, vy, w, dt)
            t = t_m
        if type(m) is ImuMeasurement:
            if not use_gyro or abs(m.yaw_rate_rps - b - w_h) > gyro_gate:
                continue
            w = m.yaw_rate_rps - b
        elif type(m) is EncoderMeasurement:
            v = enc.speed(m) / (slip + enc.slip_sin * math.sin(psi))
        else:
            continue
        vy = dvy + ss.vy(psi, v, w)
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
    F = jacobian_f(x, lag, p.ekf_vy_tau_s, p.ekf_slip_tau_s, ss, p.ekf_yaw_bias_tau_s)
    if not use_gyro:
        P = F @ P @ F.T + process_noise(p, lag, vy_var)
        return 0.5 * (P + P.T)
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
    slow_state_noise(Q, p, lag, vy_var)
    P = F @ P @ F.T + Q
    return 0.5 * (P + P.T)
