"""The EKF path's fast forms against the forms they replace, written out here as they were.

The estimator's hot path (estimator/filter.py, process.py, output.py), the sensor models
(sitl/sensors.py) and the per-tick metrics (sitl/metrics.py) were rewritten for speed with
the same operations in the same order: the filter's numbers must stay the same to the bit
(the NEES closed form: to round-off). Each reference below is the earlier code, kept only
here; bench/bench_default_speed.py measures what the rewrite gained.
"""

import math

import numpy as np
import pytest

from common.angles import wrap_pi
from common.messages import EncoderMeasurement, ImuMeasurement, PressureMeasurement, UwbMeasurement
from companion.params import Params
from estimator import blas
from estimator.ekf import Estimator
from estimator.filter import UnicycleEKF
from estimator.output import carry_state, output_covariance
from estimator.process import (IB, IPSI, IS, IV, IVY, IW, IX, IY, IYB, NX, f_state, jacobian_f,
                               predict_state, process_noise, slow_state_noise)
from estimator.sideslip import SideslipModel
from sitl.metrics import EstimatorMetrics
from sitl.sensors import Fault, SensorSuite

E = np.eye(NX)


@pytest.fixture(params=[True, False], ids=["numpy's BLAS in the kernel", "ndarray.dot between kernels"])
def path(request, monkeypatch):
    """Each update and the output covariance on both of its paths (estimator/blas.py)."""
    if request.param and not blas.check():
        pytest.skip("numpy's BLAS is not reachable from numba here (estimator/blas.py)")
    monkeypatch.setattr(blas, "AVAILABLE", request.param)
    return request.param


def ref_fuse_scalar(x, P, h, innov, r):
    pht = P @ h
    s = float(h @ pht) + r
    k = pht / s
    ikh = E - np.outer(k, h)
    P = ikh @ P @ ikh.T + r * np.outer(k, k)
    P = 0.5 * (P + P.T)
    x = x + k * innov
    x[IPSI] = wrap_pi(x[IPSI])
    return x, P, innov * innov / s


def ref_fuse_vector(x, P, H, innov, R):
    pht = P @ H.T
    S = H @ pht + R
    a, b, c, d = S[0, 0], S[0, 1], S[1, 0], S[1, 1]
    Si = np.array([[d, -b], [-c, a]]) / (a * d - b * c)
    K = pht @ Si
    ikh = E - K @ H
    P = ikh @ P @ ikh.T + K @ R @ K.T
    P = 0.5 * (P + P.T)
    x = x + K @ innov
    x[IPSI] = wrap_pi(x[IPSI])
    return x, P, float(innov @ Si @ innov)


def ref_jacobian_f(x, dt, vy_tau_s, slip_tau_s, ss, yb_tau_s):
    psi, v, w, vy = x[IPSI], x[IV], x[IW], x[IVY]
    if ss is not None:
        vy = vy + ss.vy(psi, v, w)
    pm = psi + 0.5 * w * dt
    c, s = math.cos(pm), math.sin(pm)
    dxp = -(v * s + vy * c) * dt
    dyp = (v * c - vy * s) * dt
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


def ref_output_covariance(p, x, P, ss, k, lag, vy_var):
    F = ref_jacobian_f(x, lag, p.ekf_vy_tau_s, p.ekf_slip_tau_s, ss, p.ekf_yaw_bias_tau_s)
    v = x[IV]
    for row in (IX, IY):
        F[row, IB] = -F[row, IW]
        F[row, IW] = 0.0
        F[row, IS] = -F[row, IV] * v / k
        F[row, IV] = 0.0
    F[IPSI, IW], F[IPSI, IB] = 0.0, -lag
    F[IW, :] = 0.0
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


def ref_carry_state(x, t_h, t_end, records, ss, enc, slip_mean):
    X, Y, psi, v, w, b, dvy = (float(a) for a in x[:IS])
    slip = 1.0 + slip_mean + float(x[IS])
    t = t_h
    vy = dvy + ss.vy(psi, v, w)

    def advance(X, Y, psi, dt):
        pm = psi + 0.5 * w * dt
        c, s = math.cos(pm), math.sin(pm)
        return X + (v * c - vy * s) * dt, Y + (v * s + vy * c) * dt, psi + w * dt
    for t_m, _, m in records:
        if t_m > t_end:
            break
        if t_m - t > 0.0:
            X, Y, psi = advance(X, Y, psi, t_m - t)
            t = t_m
        if type(m) is ImuMeasurement:
            w = m.yaw_rate_rps - b
        elif type(m) is EncoderMeasurement:
            v = enc.speed(m) / (slip + enc.slip_sin * math.sin(psi))
        else:
            continue
        vy = dvy + ss.vy(psi, v, w)
    if t_end - t > 0.0:
        X, Y, psi = advance(X, Y, psi, t_end - t)
    return X, Y, psi, v, w, vy


def random_state(rng):
    A = rng.standard_normal((NX, NX))
    P = A @ A.T * 10.0 ** rng.uniform(-6, -1) + np.diag(10.0 ** rng.uniform(-8, -2, NX))
    x = rng.normal(scale=[1, 1, 3, 0.1, 0.3, 0.01, 0.01, 0.05, 0.01])
    return x, 0.5 * (P + P.T)


def sideslip(on: bool) -> SideslipModel:
    ss = SideslipModel(Params(), 0.88)
    if on:
        ss.set_pressure(3000.0)
    return ss


@pytest.mark.parametrize("kind", ["gyro", "yaw", "gravity", "encoder"])
def test_fuse_scalar_is_the_written_out_joseph_update_to_the_bit(kind, path):
    rng = np.random.default_rng(1)
    ekf = UnicycleEKF()
    for _ in range(200):
        x, P = random_state(rng)
        h = np.zeros(NX)
        if kind == "gyro":
            h[IW] = h[IB] = 1.0
        elif kind == "yaw":
            h[IPSI] = h[IYB] = 1.0
        elif kind == "gravity":
            h[IPSI] = 1.0
        else:
            h[IV], h[IS], h[IPSI] = 1.05, x[IV], 0.01 * x[IV]
        innov, r = rng.normal(scale=0.01), 10.0 ** rng.uniform(-7, -3)
        ekf.x, ekf.P = x.copy(), P.copy()
        ok, d2 = ekf.fuse_scalar(h, innov, r, math.inf)
        xr, Pr, d2r = ref_fuse_scalar(x.copy(), P, h, innov, r)
        assert ok and d2 == d2r
        assert np.array_equal(ekf.x, xr) and np.array_equal(ekf.P, Pr)


def test_fuse_vector_is_the_written_out_joseph_update_to_the_bit(path):
    rng = np.random.default_rng(2)
    ekf = UnicycleEKF()
    for k in range(200):
        x, P = random_state(rng)
        H = E[:2].copy() if k % 2 else rng.standard_normal((2, NX))
        innov, r = rng.normal(scale=0.01, size=2), 10.0 ** rng.uniform(-6, -3)
        R = np.array([[r, 0.0], [0.0, r]])
        ekf.x, ekf.P = x.copy(), P.copy()
        ok, d2 = ekf.fuse_vector(H, innov, R, math.inf)
        xr, Pr, d2r = ref_fuse_vector(x.copy(), P, H, innov, R)
        assert ok and d2 == d2r
        assert np.array_equal(ekf.x, xr) and np.array_equal(ekf.P, Pr)


@pytest.mark.parametrize("ss_on", [False, True])
def test_predict_and_output_covariance_to_the_bit(ss_on, path):
    rng = np.random.default_rng(3)
    p, ss = Params(), sideslip(ss_on)
    for _ in range(200):
        x, P = random_state(rng)
        dt = rng.uniform(1e-4, 0.2)
        args = (dt, p.ekf_vy_tau_s, p.ekf_slip_tau_s, ss, p.ekf_yaw_bias_tau_s)
        xf, F = predict_state(x, *args)
        assert np.array_equal(F, ref_jacobian_f(x, *args)) and np.array_equal(jacobian_f(x, *args), F)
        assert np.array_equal(xf, f_state(x, *args))
        k, vy_var = 1.0 + rng.uniform(0.0, 0.2), rng.uniform(1e-8, 1e-4)
        assert np.array_equal(output_covariance(p, x, P, ss, k, dt, vy_var),
                              ref_output_covariance(p, x, P, ss, k, dt, vy_var))
        Fr = ref_jacobian_f(x, *args)
        Pg = Fr @ P @ Fr.T + process_noise(p, dt, vy_var)
        assert np.array_equal(output_covariance(p, x, P, ss, k, dt, vy_var, use_gyro=False), 0.5 * (Pg + Pg.T))


def test_carry_state_to_the_bit():
    rng = np.random.default_rng(4)
    e = Estimator(None, (0.3, 0.2, 0.5))
    for ss_on in (False, True):
        ss = sideslip(ss_on)
        for _ in range(50):
            x, _ = random_state(rng)
            recs, t = [], 0.0
            for i in range(25):  # records sharing time stamps, as the sensors' clocks give them
                t += rng.choice([0.0, 0.01, 0.02])
                m = rng.choice(4)
                rec = (ImuMeasurement(t, 0.0, rng.normal(scale=0.3), 0.0, 9.8, 0.0) if m == 0 else
                       EncoderMeasurement(t, rng.normal(2.0, 0.2), rng.normal(2.0, 0.2)) if m == 1 else
                       UwbMeasurement(t, 0.0, 0.0) if m == 2 else PressureMeasurement(t, 3000.0))
                recs.append((t, i, rec))
            t_end = t + rng.uniform(-0.05, 0.05)
            got = carry_state(x, 0.0, t_end, recs, ss, e.enc, e.p.ekf_slip_mean)
            assert got == ref_carry_state(x, 0.0, t_end, recs, ss, e.enc, e.p.ekf_slip_mean)


class _Pose:
    def __init__(self, x, y, psi, health=0):
        self.x_m, self.y_m, self.psi_rad, self.health = x, y, psi, health


def test_nees_closed_form_matches_solve():
    rng = np.random.default_rng(5)
    m = EstimatorMetrics()
    ref = []
    for _ in range(500):
        _, P = random_state(rng)
        est, tr = _Pose(*rng.normal(scale=0.01, size=3)), _Pose(0.0, 0.0, 0.0)
        m.add(est, tr, P)
        e = np.array([est.x_m, est.y_m, wrap_pi(est.psi_rad)])
        ref.append((e @ np.linalg.solve(P[:3, :3], e), e[:2] @ np.linalg.solve(P[:2, :2], e[:2]),
                    e[2] ** 2 / P[2, 2]))
    ref = np.array(ref)
    for got, want in ((m.nees, ref[:, 0]), (m.nees_pos, ref[:, 1]), (m.nees_psi, ref[:, 2])):
        assert np.allclose(got, want, rtol=1e-10, atol=0.0)


def test_sensor_fault_index_follows_the_faults():
    """The per-kind fault index is rebuilt whenever ``faults`` changes (inject, assignment)."""
    s = SensorSuite(None, np.random.default_rng(0))
    assert not s._fault("imu_blackout", 1.0)
    s.inject(Fault("imu_blackout", 0.5, 1.0))
    assert s._fault("imu_blackout", 1.0) and not s._fault("imu_blackout", 2.0)
    s.faults = ()
    assert not s._fault("imu_blackout", 1.0)
