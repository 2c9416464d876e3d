"""The estimator: the process model, each aiding source, the delay buffer and output
predictor, the monitors; then end to end: gating, blackout and health, delayed fusion,
consistency, accuracy.

Trajectories are generated kinematically here (straight line at 0.055 m/s, circle of
R = 0.375 m at 0.075 m/s), passed through sitl.sensors.SensorSuite and fed to the
estimator at the 100 Hz control tick.
"""

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.stats import chi2

from common.messages import (EncoderMeasurement, Health, ImuMeasurement, PressureMeasurement,
                                StateEstimate, UwbMeasurement)
from companion.params import Params
from estimator.aid_sources.gravity import heading_from_specific_force
from common.angles import wrap_pi
from estimator.ekf import (IB, IPSI, IS, IV, IVY, IW, IX, IY, IYB, NX, Estimator, SideslipModel,
                           f_state, h_uwb_vel, jacobian_f, jacobian_uwb_vel)
from estimator.horizon import DelayBuffer
from estimator.monitors import health
from estimator.process import predict_state
from sitl.sensors import Fault, SensorSuite

R_SPROCKET, TREAD = 0.027, 0.3


@dataclass
class Truth:
    t_s: float
    x_m: float
    y_m: float
    psi_rad: float
    vx_mps: float
    vy_mps: float
    psi_dot_rps: float
    omega1_rps: float
    omega2_rps: float
    fan_rpm: float
    dp_pa: float
    ax_mps2: float
    ay_mps2: float


def truth_at(t, kind, s0=0.0):
    """Kinematic truth. s0: lateral skid vy = s0 psi_dot (0 = pure unicycle)."""
    if kind == "line":
        v, w, psi = 0.055, 0.0, math.radians(30.0)
        x, y = v * t * math.cos(psi), v * t * math.sin(psi)
    elif kind == "circle":
        v, R = 0.075, 0.375
        w = v / R
        psi = w * t
        # with skid the centre moves on a circle of radius sqrt(v^2 + vy^2) / w
        vy = s0 * w
        x = (v * math.sin(psi) + vy * math.cos(psi) - vy) / w
        y = (v * (1 - math.cos(psi)) + vy * math.sin(psi)) / w
    else:
        raise ValueError(kind)
    vy = s0 * w
    return Truth(t, x, y, wrap_pi(psi), v, vy, w, (v - TREAD / 2 * w) / R_SPROCKET,
                 (v + TREAD / 2 * w) / R_SPROCKET, 0.0, 3000.0, -vy * w, v * w)


# The kinematic truth has no track slip and no friction-driven sideslip (vy = s0 psi_dot with
# a fixed s0 at most): tell the filter so. Its defaults carry the plant's slip and sideslip
# models, which these trajectories do not follow; an s0 of 7 cm is what the vy state must take.
KINEMATIC_EST = dict(ekf_slip_mean=0.0, ekf_slip_sin=0.0, ekf_vy_model_gain=0.0, ekf_vy_s0_sigma_m=0.07)


def simulate(kind="line", seed=0, T=30.0, sens=None, est=None, faults=(), s0=0.0, hook=None):
    """Run sensors + estimator at 100 Hz. Returns per-tick arrays and the estimator."""
    rng = np.random.default_rng(seed)
    s = SensorSuite(None, rng, faults, imu_truth_accel="kinematic", **(sens or {}))
    tr0 = truth_at(0.0, kind, s0)
    e = Estimator(None, StateEstimate(0.0, tr0.x_m, tr0.y_m, tr0.psi_rad, tr0.vx_mps, tr0.psi_dot_rps),
                  **{**KINEMATIC_EST, **(est or {})})
    n = int(round(T / 0.01))
    t_arr, err, health, nees3 = np.zeros(n + 1), np.zeros((n + 1, 3)), np.zeros(n + 1, int), np.zeros(n + 1)
    for k in range(n + 1):
        t = k * 0.01
        tr = truth_at(t, kind, s0)
        for m in s.poll(tr):
            if hook is not None:
                m = hook(m)
                if m is None:
                    continue
            e.update(m)
        e.predict(t)
        o = e.estimate()
        t_arr[k] = t
        err[k] = (o.x_m - tr.x_m, o.y_m - tr.y_m, wrap_pi(o.psi_rad - tr.psi_rad))
        health[k] = int(o.health)
        th, xh, Ph = e.horizon()
        trh = truth_at(max(th, 0.0), kind, s0)
        d = np.array([xh[IX] - trh.x_m, xh[IY] - trh.y_m, wrap_pi(xh[IPSI] - trh.psi_rad)])
        nees3[k] = d @ np.linalg.solve(Ph[:3, :3], d)
    return t_arr, err, health, nees3, e


def rmse_pos(err, k0=0):
    return math.sqrt(np.mean(err[k0:, 0] ** 2 + err[k0:, 1] ** 2))


def rmse_psi_deg(err, k0=0):
    return math.degrees(math.sqrt(np.mean(err[k0:, 2] ** 2)))


# --- process model and filter core -------------------------------------------------------
def numjac(fun, x, eps=1e-6):
    f0 = fun(x)
    J = np.zeros((len(f0), len(x)))
    for i in range(len(x)):
        dx = np.zeros(len(x))
        dx[i] = eps
        J[:, i] = (fun(x + dx) - fun(x - dx)) / (2 * eps)
    return J


@pytest.mark.parametrize("dt", [0.001, 0.01, 0.1, 0.5])
def test_process_jacobian_matches_finite_differences(dt):
    rng = np.random.default_rng(3)
    ss = SideslipModel(Params(), 0.88)
    ss.set_pressure(3000.0)
    for _ in range(20):
        x = rng.normal(size=NX) * np.array([1, 1, 3, 0.2, 0.5, 0.01, 0.05, 0.05, 0.03])
        F = jacobian_f(x, dt, 5.0, 3.0, None, 40.0)
        assert np.allclose(F, numjac(lambda z: f_state(z, dt, 5.0, 3.0, None, 40.0), x), atol=1e-8)
        # with the sideslip model (yaw rates where s0 is inside its clip)
        x[IW] = rng.uniform(-0.4, 0.4)
        F = jacobian_f(x, dt, 5.0, 3.0, ss, 40.0)
        assert np.allclose(F, numjac(lambda z: f_state(z, dt, 5.0, 3.0, ss, 40.0), x, 1e-7), atol=1e-6)
        # f_state is the state half of predict_state, the one pass the filter runs
        assert np.array_equal(f_state(x, dt, 5.0, 3.0, ss, 40.0), predict_state(x, dt, 5.0, 3.0, ss, 40.0)[0])


def model_as_written(x, dt, vy_tau_s, slip_tau_s, ss, yb_tau_s):
    """x' = f(x, dt) as estimator/process.py's docstring writes it (mid-point heading)."""
    psi, v, w = x[IPSI], x[IV], x[IW]
    vy_t = x[IVY] + (ss.vy(psi, v, w) if ss is not None else 0.0)
    pm = psi + 0.5 * w * dt
    out = x.copy()
    out[IX] += (v * math.cos(pm) - vy_t * math.sin(pm)) * dt
    out[IY] += (v * math.sin(pm) + vy_t * math.cos(pm)) * dt
    out[IPSI] = psi + w * dt
    out[IVY] *= math.exp(-dt / vy_tau_s)
    out[IS] *= math.exp(-dt / slip_tau_s)
    out[IYB] *= math.exp(-dt / yb_tau_s)
    return out


@pytest.mark.parametrize("dt", [0.001, 0.01, 0.1, 0.5])
def test_predicted_state_is_the_documented_model(dt):
    """What the filter propagates (predict_state: f and F in one pass) is the model written
    out, to the bit, with and without the sideslip model."""
    rng = np.random.default_rng(5)
    ss = SideslipModel(Params(), 0.88)
    ss.set_pressure(3000.0)
    for model in (None, ss):
        for _ in range(20):
            x = rng.normal(size=NX) * np.array([1, 1, 3, 0.2, 0.5, 0.01, 0.05, 0.05, 0.03])
            x[IW] = rng.uniform(-0.4, 0.4)
            xf, F = predict_state(x, dt, 5.0, 3.0, model, 40.0)
            assert np.array_equal(xf, model_as_written(x, dt, 5.0, 3.0, model, 40.0))
            assert np.array_equal(F, jacobian_f(x, dt, 5.0, 3.0, model, 40.0))


def test_a_given_s0_replaces_the_balance_until_taken_back():
    """SideslipModel.give_s0: vy = s0 w with d vy / d w = s0, clamped to l / 2, kept when a
    pressure sample repacks the model; None (or NaN) gives the balance back as it was. The
    filter's process model (compiled where numba is) and its Jacobian follow it."""
    p = Params()
    ss = SideslipModel(p, 0.88)
    ss.set_pressure(3000.0)
    balance = ss.k
    ss.give_s0(0.02)
    assert ss.vy(0.7, 0.1, 0.25) == 0.02 * 0.25 and ss.grad(0.7, 0.1, 0.25) == (0.0, 0.0, 0.02)
    ss.set_pressure(2500.0)
    assert ss.vy(0.7, 0.1, -0.3) == 0.02 * -0.3
    ss.give_s0(10.0)
    assert ss.vy(0.0, 0.1, 0.2) == 0.5 * p.l * 0.2
    ss.give_s0(float("nan"))
    ss.set_pressure(3000.0)
    assert ss.k == balance
    ss.give_s0(-0.015)
    rng = np.random.default_rng(11)
    for dt in (0.001, 0.01, 0.1):
        for _ in range(10):
            x = rng.normal(size=NX) * np.array([1, 1, 3, 0.2, 0.5, 0.01, 0.05, 0.05, 0.03])
            xf, F = predict_state(x, dt, 5.0, 3.0, ss, 40.0)
            assert np.array_equal(xf, model_as_written(x, dt, 5.0, 3.0, ss, 40.0))
            assert np.allclose(F, numjac(lambda z: f_state(z, dt, 5.0, 3.0, ss, 40.0), x, 1e-7), atol=1e-6)
    ss.give_s0(None)
    assert ss.s0_given is None


def test_encoder_update_learns_the_slip():
    """Tracks slipping 8% more than the prior says: the slip state takes it up and the
    speed estimate is the ground speed, not the track speed."""
    e = Estimator(None, StateEstimate(0.0, 0.0, 0.0, 0.0, 0.05, 0.0), ekf_delay_s=0.0,
                  ekf_slip_mean=0.02, ekf_slip_sin=0.0, ekf_vy_model_gain=0.0, ekf_slip_tau_s=100.0)
    v = 0.05
    for k in range(1, 1501):
        t = k * 0.01
        if k % 2 == 0:
            om = v * 1.10 / R_SPROCKET
            e.update(EncoderMeasurement(t, om, om))
        if k % 2 == 0:
            e.update(UwbMeasurement(t, v * t + 0.0, 0.0))
        e.predict(t)
    assert e.x[IS] == pytest.approx(0.08, abs=0.02)
    assert e.estimate().v_mps == pytest.approx(v, abs=0.002)


def test_uwb_velocity_jacobian_matches_finite_differences():
    rng = np.random.default_rng(4)
    for _ in range(20):
        x = rng.normal(size=NX)
        assert np.allclose(jacobian_uwb_vel(x), numjac(h_uwb_vel, x), atol=1e-8)


def test_filterpy_predict_uses_nonlinear_model():
    e = Estimator(None, StateEstimate(0.0, 0.0, 0.0, 0.0, 0.1, 0.5))
    x0 = e.ekf.x.copy()
    e.ekf.Q = np.zeros((NX, NX))
    e.ekf.predict(0.01)
    args = (0.01, e.p.ekf_vy_tau_s, e.p.ekf_slip_tau_s, e.ss, e.p.ekf_yaw_bias_tau_s)
    assert np.allclose(e.ekf.x, f_state(x0, *args))
    assert np.allclose(e.ekf.F, jacobian_f(x0, *args))
    # filterpy's own predict ran: it keeps the prior
    assert np.array_equal(e.ekf.x_prior, e.ekf.x) and np.array_equal(e.ekf.P_prior, e.ekf.P)


def converged(**over):
    """An estimator with no delay, at rest at the origin heading 0, after 2 s of UWB, IMU and
    encoders that agree with that."""
    e = Estimator(None, StateEstimate(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), ekf_delay_s=0.0, **over)
    g = e.p.g * math.cos(math.radians(e.p.gamma_deg))
    for k in range(1, 201):
        t = k * 0.01
        e.update(ImuMeasurement(t, 0.0, 0.0, 0.0, g, 0.0))
        if k % 2 == 0:
            e.update(EncoderMeasurement(t, 0.0, 0.0))
        if k % 10 == 0:
            e.update(UwbMeasurement(t, 0.0, 0.0))
        e.predict(t)
    return e


# --- aiding sources: UWB ----------------------------------------------------------------------
def test_uwb_position_reset_after_rejection_timeout():
    """A UWB that jumps by 1 m is gated out, until every sample has been rejected for
    ekf_uwb_reset_s: then the position is reset to it, with the measurement's variance."""
    e = converged()
    st, p = e.stats, e.p
    n_fused = st["uwb_fused"]
    t0 = e.t_h
    k = 0
    while st["uwb_resets"] == 0:
        k += 1
        e.update(UwbMeasurement(t0 + 0.1 * k, 1.0, 0.0))
        e.predict(t0 + 0.1 * k)
        assert k < 100
    assert st["uwb_fused"] == n_fused and st["uwb_rejected"] == k
    assert p.ekf_uwb_reset_s - 1e-9 <= 0.1 * (k - 1) <= p.ekf_uwb_reset_s + 0.1 + 1e-9  # the first one past it
    assert e.x[IX] == 1.0 and e.x[IY] == 0.0
    r = max(p.ekf_uwb_sigma_m, p.ekf_uwb_sigma_floor_m) ** 2
    assert e.ekf.P[IX, IX] == r and e.ekf.P[IX, IY] == 0.0 and e.ekf.P[IX, IPSI] == 0.0
    e.update(UwbMeasurement(t0 + 0.1 * k + 0.1, 1.0, 0.0))  # and fused again from there
    e.predict(t0 + 0.1 * k + 0.1)
    assert st["uwb_fused"] == n_fused + 1


def test_uwb_device_sigma_and_velocity():
    """A device sigma above ekf_uwb_sigma_m widens R; the tag's velocity is fused only with
    ekf_uwb_use_vel and when the record has one."""
    for use_vel, vel, fused in ((0, 0.05, 0), (1, float("nan"), 0), (1, 0.05, 1)):
        e = converged(ekf_uwb_use_vel=use_vel)
        e.update(UwbMeasurement(e.t_h + 0.01, 0.0, 0.0, vel, 0.0))
        e.predict(e.t_h + 0.01)
        assert e.stats["uwb_vel_fused"] == fused
        if fused:
            assert e.x[IV] > 0.0
    a, b = converged(), converged()
    a.update(UwbMeasurement(a.t_h + 0.01, 0.02, 0.0))
    b.update(UwbMeasurement(b.t_h + 0.01, 0.02, 0.0, sigma_m=0.5))
    for e in (a, b):
        e.predict(e.t_h + 0.01)
    assert 0.0 < b.x[IX] < a.x[IX]


# --- aiding sources: IMU gyro and yaw, gravity ---------------------------------------------
def test_imu_yaw_skipped_when_nan_gyro_always_fused():
    e = converged()
    st = dict(e.stats)
    g = e.p.g * math.cos(math.radians(e.p.gamma_deg))
    e.update(ImuMeasurement(e.t_h + 0.01, float("nan"), 0.0, 0.0, g, 0.0))
    e.predict(e.t_h + 0.01)
    assert e.stats["gyro_fused"] == st["gyro_fused"] + 1
    assert e.stats["yaw_fused"] == st["yaw_fused"] and e.stats["yaw_rejected"] == st["yaw_rejected"]
    assert e.stats["acc_fused"] == st["acc_fused"] + 1


def test_gravity_heading_skips_samples_off_the_gravity_magnitude():
    e = converged()
    n = e.stats["acc_skipped"]
    g = e.p.g * math.cos(math.radians(e.p.gamma_deg))
    e.update(ImuMeasurement(e.t_h + 0.01, 0.0, 0.0, 0.0, g * (1.0 + 2.0 * e.p.ekf_acc_mag_tol), 0.0))
    e.predict(e.t_h + 0.01)
    assert e.stats["acc_skipped"] == n + 1
    # the heading from gravity (centripetal part removed) is the truth's
    psi, v, w = 0.7, 0.05, 0.2
    assert heading_from_specific_force(g * math.sin(psi), g * math.cos(psi) + v * w, v, w) == pytest.approx(psi)


def test_gyro_bias_step_is_caught_and_reset():
    """A 0.05 rad/s step in the gyro bias: the gyro check flags it ('gyro'), resets the bias,
    and clears once a window passes."""
    t, _, health_, _, e = simulate("line", seed=16, T=12.0, faults=(Fault("gyro_bias_step", 5.0, value=0.05),))
    assert e.stats["gyro_faults"] >= 1
    assert np.any(health_[t > 5.0] == Health.DEGRADED) and health_[-1] == Health.OK
    assert not e.gyro_fault


# --- aiding sources: encoders, pressure gauge ---------------------------------------------
def test_track_ratio_is_the_slip_prior_plus_the_state():
    e = Estimator(None, (0.0, 0.0, 0.0), ekf_slip_mean=0.03, ekf_slip_sin=0.08, gamma_deg=30.0)
    x = np.zeros(NX)
    x[IPSI], x[IS] = 0.4, 0.01
    want = 1.0 + 0.03 + 0.08 * math.cos(math.radians(30.0)) * math.sin(0.4) + 0.01
    assert e.track_ratio(x) == pytest.approx(want, rel=1e-15)


# --- repeatability, reset, bookkeeping ------------------------------------------------------
def test_seeded_repeatability():
    a = simulate("circle", seed=5, T=5.0)
    b = simulate("circle", seed=5, T=5.0)
    c = simulate("circle", seed=6, T=5.0)
    assert np.array_equal(a[1], b[1])
    assert not np.array_equal(a[1], c[1])
    assert a[4].stats == b[4].stats


def test_reset_and_api():
    e = Estimator(None, (1.0, 2.0, 0.5), t_s=3.0)
    o = e.estimate()
    assert (o.t_s, o.x_m, o.y_m, o.psi_rad, o.health) == (3.0, 1.0, 2.0, 0.5, Health.OK)
    assert e.covariance.shape == (NX, NX)
    e.reset(StateEstimate(10.0, -1.0, 0.5, 4.0, 0.05, 0.0, pos_sigma_m=0.2), None)
    o = e.estimate()
    assert o.t_s == 10.0 and o.x_m == -1.0 and o.psi_rad == pytest.approx(wrap_pi(4.0))
    assert o.pos_sigma_m == pytest.approx(0.2)
    e.update(PressureMeasurement(10.0, 2000.0))
    e.predict(10.2)
    assert e.last_dp_pa == 2000.0
    with pytest.raises(TypeError):
        e.update("not a measurement")


def test_pressure_feeds_the_sideslip_model_and_a_freeze_degrades():
    e = Estimator(None, (0.0, 0.0, 0.0), ekf_delay_s=0.0)
    assert e.ss.c == 0.0  # no gauge yet: no modelled sideslip
    e.update(PressureMeasurement(0.0, 3000.0))
    e.predict(0.0)
    c = e.ss.c
    assert c > 0.0 and e.last_dp_pa == 3000.0 and e.last_dp_t_s == 0.0
    e.update(PressureMeasurement(0.02, 4000.0))  # more suction, more normal force
    e.predict(0.02)
    assert 0.0 < e.ss.c < c
    for k in range(2, e.p.ekf_baro_freeze_n + 2):
        e.update(PressureMeasurement(k * 0.02, 4000.0))
        e.predict(k * 0.02)
    assert e.baro_frozen and "baro" in e.health()[1]


def test_pressure_freeze_flag():
    e = Estimator(None, (0.0, 0.0, 0.0), ekf_delay_s=0.0)
    for k in range(30):
        e.update(PressureMeasurement(k * 0.02, 3000.0 + (k % 2) * 0.4))
        e.predict(k * 0.02)
    assert not e.baro_frozen
    for k in range(30, 60):
        e.update(PressureMeasurement(k * 0.02, 3000.0))
        e.predict(k * 0.02)
    assert e.baro_frozen


def test_covariance_symmetric_positive_after_run():
    *_, e = simulate("circle", seed=1, T=10.0)
    P = e.ekf.P
    assert np.array_equal(P, P.T)
    assert np.all(np.linalg.eigvalsh(P) > 0.0)
    assert np.all(np.linalg.eigvalsh(e.covariance) > 0.0)


def test_heading_wraps_through_pi():
    """Heading west (psi = +-pi): yaw and gravity innovations must wrap."""
    e = Estimator(None, StateEstimate(0.0, 0.0, 0.0, math.pi - 0.01, 0.05, 0.02), ekf_delay_s=0.0)
    g = 9.81
    for k in range(1, 301):
        t = k * 0.01
        psi = wrap_pi(math.pi - 0.01 + 0.02 * t)
        e.update(ImuMeasurement(t, psi, 0.02, g * math.sin(psi), g * math.cos(psi) + 0.05 * 0.02, 0.0))
        e.predict(t)
        assert abs(wrap_pi(e.estimate().psi_rad - psi)) < math.radians(0.5)
    assert e.stats["yaw_rejected"] == 0 and e.stats["acc_rejected"] == 0


def test_gravity_heading_skipped_on_horizontal_surfaces():
    for gamma, fused in ((0.0, True), (60.0, True), (80.0, False), (90.0, False), (-90.0, False)):
        *_, e = simulate("line", T=2.0, sens=dict(gamma_deg=gamma), est=dict(gamma_deg=gamma))
        assert (e.stats["acc_fused"] > 0) == fused, gamma
        if not fused:
            assert e.stats["acc_skipped"] > 0


def test_late_measurement_fused_at_horizon_or_dropped():
    e = Estimator(None, (0.0, 0.0, 0.0), ekf_delay_s=0.1)
    e.predict(1.0)  # horizon at 0.9
    e.update(UwbMeasurement(0.8, 0.01, 0.0))
    assert e.stats["late"] == 1
    e.update(UwbMeasurement(0.2, 0.01, 0.0))
    assert e.stats["dropped_late"] == 1


# --- delay buffer, output predictor, monitors ---------------------------------------------
def test_delay_buffer_orders_by_stamp_and_drops_the_oldest():
    b = DelayBuffer(3)
    assert not b.push(0.3, "c") and not b.push(0.1, "a") and not b.push(0.3, "d")
    assert b.push(0.2, "b")  # four: the oldest (a) goes
    assert [m for *_, m in b.items] == ["b", "c", "d"]
    assert [m for *_, m in b.take_due(0.3)] == ["b", "c", "d"] and len(b) == 0
    b.push(0.5, "e")
    assert b.take_due(0.4) == [] and len(b) == 1


def test_output_without_lag_is_the_horizon():
    e = converged()
    o = e.estimate()
    th, x, P = e.horizon()
    assert o.t_s == th and (o.x_m, o.y_m, o.psi_rad, o.v_mps, o.psi_dot_rps) == tuple(x[:5])
    assert np.array_equal(e.covariance, P)


def test_output_predictor_integrates_the_buffered_gyro():
    """With a delay, the estimate is the horizon state carried through the buffered gyro
    samples: the heading moves by (gyro - bias) over the lag."""
    e = Estimator(None, (0.0, 0.0, 0.0), ekf_delay_s=0.1)
    g = e.p.g
    for k in range(1, 21):
        e.update(ImuMeasurement(k * 0.01, 0.0, 0.2, 0.0, g, 0.0))
    e.predict(0.2)
    th, x, _ = e.horizon()
    o = e.estimate()
    assert th == pytest.approx(0.1)
    assert o.psi_rad - x[IPSI] == pytest.approx((0.2 - x[IB]) * 0.1, rel=0.02)
    assert e.covariance[IPSI, IPSI] > 0.0


def test_health_verdicts():
    p = Params()
    P = np.eye(NX) * 1e-4
    fresh = (("uwb", 1.0, 1.0), ("imu", 1.0, 0.2), ("enc", 1.0, 0.2))
    assert health(p, 1.0, P, fresh, 1.0, False, False) == (Health.OK, ())
    stale = (("uwb", 0.0, 1.0), ("imu", 1.4, 0.2), ("enc", 0.5, 0.2))
    assert health(p, 1.5, P, stale, 9.0, True, True) == (Health.DEGRADED, ("uwb", "enc", "heading", "gyro", "baro"))
    Pbig = P.copy()
    Pbig[IX, IX] = 1.0
    assert health(p, 1.0, Pbig, fresh, 1.0, False, False) == (Health.FAILED, ("covariance",))


# --- gating ----------------------------------------------------------------------------
def test_gating_rejects_half_metre_outliers():
    """25 samples in a row moved by 0.5 m: the estimate must end where it would have, had
    those samples simply been lost."""
    sens = dict(uwb_outlier_prob=0.0)

    def hook_bad(m):
        if isinstance(m, UwbMeasurement) and 10.0 <= m.t_s < 10.5:
            return UwbMeasurement(m.t_s, m.x_m + 0.5, m.y_m, sigma_m=m.sigma_m)
        return m

    def hook_lost(m):
        return None if isinstance(m, UwbMeasurement) and 10.0 <= m.t_s < 10.5 else m

    ref = simulate("line", seed=2, T=12.0, sens=sens, hook=hook_lost)
    bad = simulate("line", seed=2, T=12.0, sens=sens, hook=hook_bad)
    moved = np.hypot(bad[1][:, 0] - ref[1][:, 0], bad[1][:, 1] - ref[1][:, 1])
    assert moved.max() < 0.01
    assert bad[4].stats["uwb_rejected"] >= ref[4].stats["uwb_rejected"] + 25
    # and a single one, well converged
    e = bad[4]
    before = e.estimate()
    e.update(UwbMeasurement(e.t_h + 0.01, before.x_m + 0.5, before.y_m))
    e.predict(e.t_now + 0.02)
    after = e.estimate()
    assert math.hypot(after.x_m - before.x_m - 0.055 * 0.02 * math.cos(math.radians(30)),
                      after.y_m - before.y_m - 0.055 * 0.02 * math.sin(math.radians(30))) < 0.01


def test_default_outliers_are_gated_and_counted():
    *_, e = simulate("circle", seed=3, T=20.0)
    n = e.stats["uwb_fused"] + e.stats["uwb_rejected"]
    assert 0.01 < e.stats["uwb_rejected"] / n < 0.06  # 2% outliers + a few tail rejections
    assert e.stats["uwb_resets"] == 0


# --- blackout and health -----------------------------------------------------------------
@pytest.mark.parametrize("kind", ["line", "circle"])
def test_uwb_blackout_degrades_then_recovers(kind):
    t0, dur = 10.0, 3.0
    t, err, health, _, e = simulate(kind, seed=4, T=18.0, sens=dict(uwb_blackout_t_s=t0, uwb_blackout_s=dur))
    pos = np.hypot(err[:, 0], err[:, 1])
    assert pos.max() < 0.10
    during = (t >= t0 + e.p.ekf_uwb_timeout_s + 0.2) & (t < t0 + dur)
    assert np.all(health[during] == Health.DEGRADED)
    assert np.all(health[t < t0] == Health.OK)
    recovered = t[(t > t0 + dur) & (health == Health.OK)]
    assert recovered.size and recovered[0] < t0 + dur + 2.0
    assert np.all(health[t >= recovered[0]] == Health.OK)


def test_imu_timeout_degrades_and_long_uwb_loss_fails():
    e = Estimator(None, (0.0, 0.0, 0.0))
    e.predict(0.5)
    h, why = e.health()
    assert h == Health.DEGRADED and set(why) == {"imu", "enc"}
    e.predict(600.0)  # no aiding at all for 10 min: the covariance says so
    assert e.estimate().health == Health.FAILED


# --- delayed measurements -----------------------------------------------------------------
@pytest.mark.slow
def test_delay_compensation_beats_fusing_as_current():
    """UWB arrives 50-100 ms after its stamp. The delayed-horizon filter fuses it at its
    time; a filter with no horizon (ekf_delay_s = 0) fuses it as if current."""
    sens = dict(uwb_sigma_m=0.02, uwb_latency_s=0.15, uwb_latency_jitter_s=0.05, uwb_outlier_prob=0.0,
                enc_dropout_prob=1.0)  # no encoders: speed comes from UWB, so timing matters
    res = {}
    for name, est in (("comp", dict(ekf_delay_s=0.2)), ("naive", dict(ekf_delay_s=0.0, ekf_late_max_s=1.0))):
        r = [rmse_pos(simulate(kind, seed=s, T=20.0, sens=sens, est=est)[1], 500)
             for kind in ("line", "circle") for s in (0, 1)]
        res[name] = r
    assert all(c < n for c, n in zip(res["comp"], res["naive"])), res
    assert np.mean(res["comp"]) < 0.7 * np.mean(res["naive"]), res


# --- consistency and accuracy ---------------------------------------------------------------
# The consistency test gives the filter the errors the sensors really make (white noise,
# gyro bias random walk, no unmodelled biases) and a process noise that fits a kinematic
# trajectory; the accuracy test runs the defaults against the full sensor models.
MATCHED_SENS = dict(imu_yaw_bias_sigma_rad=0.0, imu_acc_bias_sigma_mps2=0.0, uwb_outlier_prob=0.0)
MATCHED_EST = dict(ekf_enc_slip_frac=0.0, ekf_enc_sigma_mps=0.001, ekf_q_accel_mps2=0.001,
                   ekf_q_yaw_acc_rps2=0.002, ekf_q_pos_mps=1e-4, ekf_vy_sigma_mps=5e-4,
                   ekf_q_psi_rad_rts=5e-4, ekf_acc_sigma_mps2=0.02, ekf_yaw_sigma_rad=math.radians(0.2))


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["line", "circle"])
def test_nees_within_chi2_band(kind):
    runs, n = 8, 3
    per_run = [simulate(kind, seed=s, T=20.0, sens=MATCHED_SENS, est=MATCHED_EST)[3][300:].mean()
               for s in range(runs)]
    lo, hi = chi2.ppf([0.025, 0.975], runs * n) / runs
    mean = float(np.mean(per_run))
    assert lo <= mean <= hi, (mean, lo, hi, per_run)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["line", "circle"])
def test_nees_within_chi2_band_at_defaults_with_full_sensor_models(kind):
    """The defaults against everything the sensors do, biases and outliers included."""
    runs, n = 8, 3
    per_run = [simulate(kind, seed=s, T=20.0)[3][300:].mean() for s in range(runs)]
    lo, hi = chi2.ppf([0.025, 0.975], runs * n) / runs
    mean = float(np.mean(per_run))
    assert lo <= mean <= hi, (mean, lo, hi, per_run)


@pytest.mark.slow
@pytest.mark.parametrize("kind,s0", [("line", 0.0), ("circle", 0.0), ("circle", -0.07)])
def test_accuracy_with_default_parameters(kind, s0):
    """Full sensor models (5 cm UWB with 2% outliers and 50-100 ms delay, IMU yaw with a
    slow 1.5 deg error, accelerometer bias, gyro bias); s0 adds the lateral skid of a
    skid-steered turn (vy = s0 psi_dot), which the unicycle alone would miss."""
    for seed in (0, 1):
        t, err, health, _, e = simulate(kind, seed=seed, T=30.0, s0=s0)
        assert rmse_pos(err, 200) <= 0.025
        assert rmse_psi_deg(err, 200) <= 1.0
        assert np.all(health[200:] == Health.OK)
