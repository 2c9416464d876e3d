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

from common.jit import HAVE_NUMBA, njit
from common.messages import EncoderMeasurement, ImuMeasurement
from estimator import blas
from estimator.aid_sources.encoders import EncoderAiding
from estimator.process import (IB, IPSI, IS, IV, IVY, IW, IX, IY, IYB, NX, SS_OFF, advance_pose, noise_constants,
                               output_jacobian, output_jacobian_kernel, predict_state, process_noise, slow_noise)
from estimator.sideslip import SideslipModel, vy_of
# numba's disk cache (cache=True) is checked against this file only, not the functions it
# inlines from others: a change to estimator/sideslip.py's vy_of or grad_of (the given s0,
# 2026-12-17) must come with a change here, or a checkout keeps running the old kernels.

_F64 = np.dtype(np.float64)


# Kinds of the buffered records in the rows (t_s, kind, value) the kernel reads (``record_row``).
IMU_ROW, ENC_ROW = 1.0, 2.0


def record_row(m: Any, enc: EncoderAiding) -> tuple[float, float]:
    """(kind, value) of a buffered record in its row for ``carry_kernel``: a gyro sample
    (IMU_ROW, its yaw rate), an encoder sample (ENC_ROW, the track speed it reports), any
    other (0, 0): its time stamp still splits the integration."""
    kind = type(m)
    if kind is ImuMeasurement:
        return IMU_ROW, m.yaw_rate_rps
    if kind is EncoderMeasurement:
        return ENC_ROW, enc.speed(m)
    return 0.0, 0.0


def carry_state(x: np.ndarray, t_h: float, t_end: float, records: Iterable[tuple[float, int, Any]],
                ss: SideslipModel, enc: EncoderAiding, slip_mean: float,
                use_gyro: bool = True,
                gyro_gate: float = math.inf) -> tuple[float, float, float, float, float, float]:
    """(X, Y, psi, v, w, vy) at t_end from the horizon state x at t_h, integrated through the
    buffered records (t_s, seq, record), time-ordered, up to t_end: ``carry_kernel`` on
    their rows (the Estimator hands it the rows its buffer keeps, estimator/horizon.py)."""
    rows = np.array([(t, *record_row(m, enc)) for t, _, m in records], dtype=float).reshape(-1, 3)
    return carry_kernel(x, float(t_h), float(t_end), rows, ss.k, float(slip_mean), float(enc.slip_sin),
                        bool(use_gyro), float(gyro_gate))


# The loop over the ~16-20 buffered records of every tick, jitted: in Python it took 9.7 us a
# tick (timeit, 16 records; 14 us in the closed loop), now 1.8 us on the rows the buffer
# keeps (a push and take 0.5 -> 1.2 us for writing them, 2.5 pushes a tick). The same
# operations in the same order as the Python loop it replaces (to the bit:
# tests/test_ekf_speed_equivalence.py, and replays of recorded runs).
@njit(cache=True)
def carry_kernel(x, t_h, t_end, rows, ss_k, slip_mean, slip_sin, use_gyro, gyro_gate):
    """``carry_state`` on rows (t_s, kind, value) (``record_row``). use_gyro False (the gyro
    is out): the yaw rate stays the filter's; so it does for a gyro sample further than
    gyro_gate from the filter's yaw rate (a gyro failing: the gross check needs a few
    samples to say so, and the output must not turn by them meanwhile). The lateral speed is
    evaluated only when the pose is advanced (records sharing a time stamp changed v or w:
    one sideslip evaluation instead of one per record; psi does not change between them)."""
    X, Y, psi, v, w, b, dvy = x[IX], x[IY], x[IPSI], x[IV], x[IW], x[IB], x[IVY]
    w_h = w
    slip = 1.0 + slip_mean + x[IS]
    t = t_h
    vy = dvy + vy_of(ss_k, psi, v, w)
    stale = False  # v or w changed since vy was evaluated
    for r in range(len(rows)):
        row = rows[r]  # rows[r][k]: an array's in the kernel, a list's in plain Python (no numba)
        t_m = row[0]
        if t_m > t_end:
            break
        dt = t_m - t
        if dt > 0.0:
            if stale:
                vy = dvy + vy_of(ss_k, psi, v, w)
                stale = False
            X, Y, psi = advance_pose(X, Y, psi, v, vy, w, dt)
            t = t_m
        kind = row[1]
        if kind == IMU_ROW:
            rate = row[2]
            if not use_gyro or abs(rate - b - w_h) > gyro_gate:
                continue
            w = rate - b
        elif kind == ENC_ROW:
            v = row[2] / (slip + slip_sin * math.sin(psi))
        else:
            continue
        stale = True
    if stale:
        vy = dvy + vy_of(ss_k, psi, v, w)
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
    c = noise_constants(p)
    v = x.item(IV)
    rv = c[13] + (c[14] * v) ** 2  # ekf_enc_sigma_mps^2 + (ekf_enc_slip_frac v)^2 (libm's pow)
    if blas.AVAILABLE and P.dtype == _F64 and x.dtype == _F64 and P.flags.c_contiguous:
        return _covariance_blas(x, P, float(lag), float(k), p.ekf_vy_tau_s, p.ekf_slip_tau_s, p.ekf_yaw_bias_tau_s,
                                SS_OFF if ss is None else ss.k, ss is not None, rv, float(vy_var), c)
    F = output_jacobian(x, lag, k, p.ekf_vy_tau_s, p.ekf_slip_tau_s, ss, p.ekf_yaw_bias_tau_s)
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


if not HAVE_NUMBA:  # the numpy form (common/jit.py)
    def _close(A, lag, rv, vy_var, c):  # noqa: F811
        A += np.diag(_out_noise(lag, rv, vy_var, c))
        P = A + A.T
        P *= 0.5
        return P


if blas.LIBRARY is not None:  # F, F P F^T and the close in one call, numpy's BLAS inside (estimator/blas.py)
    @njit(cache=True)
    def _covariance_blas(x, P, lag, k, vy_tau_s, slip_tau_s, yb_tau_s, ss_k, has_ss, rv, vy_var, c):
        F = output_jacobian_kernel(x, lag, k, vy_tau_s, slip_tau_s, yb_tau_s, ss_k, has_ss)
        return _close(blas.gemm(blas.gemm(F, P, blas.NO), F, blas.TR), lag, rv, vy_var, c)

if not HAVE_NUMBA:  # plain Python (common/jit.py): a list indexes faster than an array, its floats compute faster
    _carry_rows = carry_kernel

    def carry_kernel(x, t_h, t_end, rows, *rest):  # noqa: F811
        return _carry_rows(x.tolist(), t_h, t_end, rows.tolist(), *rest)
