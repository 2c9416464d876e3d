"""Sensor models: rates, noise, latency, quantisation, faults, seeded repeatability."""

import math
from dataclasses import dataclass, replace

import numpy as np
import pytest

from common.messages import EncoderMeasurement, ImuMeasurement, PressureMeasurement, UwbMeasurement
from estimator.params import ESTIMATOR_SPECS, resolve
from sitl.params import SIM_SPECS
from sitl.sensors import Fault, SensorSuite


@dataclass
class Truth:
    """Stand-in for sitl.plant.PlantTruth: only the fields the sensors read."""
    t_s: float = 0.0
    x_m: float = 1.0
    y_m: float = 2.0
    psi_rad: float = 0.3
    vx_mps: float = 0.055
    vy_mps: float = 0.0
    psi_dot_rps: float = 0.1
    omega1_rps: float = 2.0
    omega2_rps: float = 2.2
    fan_rpm: float = 20000.0
    dp_pa: float = 3000.0
    ax_mps2: float = 0.0
    ay_mps2: float = 0.0


def run(seconds=10.0, dt=0.001, seed=0, faults=(), truth=None, **over):
    s = SensorSuite(None, np.random.default_rng(seed), faults, **over)
    tr = truth or Truth()
    out = []
    for k in range(int(round(seconds / dt)) + 1):
        t = k * dt
        for m in s.poll(replace(tr, t_s=t)):
            out.append((t, m))
    return s, out


def of(out, kind):
    return [m for _, m in out if isinstance(m, kind)]


def test_every_parameter_documented_and_valid():
    for s in ESTIMATOR_SPECS + tuple(s for s in SIM_SPECS if s.group == "sensors"):
        assert s.doc and s.unit and s.name.split("_")[0] in ("uwb", "imu", "enc", "baro", "ekf")
        assert s.check(s.default) == s.default
    with pytest.raises(ValueError, match="uwb_rate_hz"):
        resolve(None, uwb_rate_hz=-1.0)
    with pytest.raises(ValueError, match="unknown"):
        resolve(None, uwb_rat_hz=10.0)


def test_same_seed_same_records_and_streams_independent():
    _, a = run(3.0, seed=7)
    _, b = run(3.0, seed=7)
    _, c = run(3.0, seed=8)
    assert repr(a) == repr(b)  # repr: NaN fields compare unequal
    assert repr(a) != repr(c)
    # changing one sensor's settings leaves the other sensors' noise as it was
    _, d = run(3.0, seed=7, uwb_rate_hz=20.0)
    assert of(a, ImuMeasurement) == of(d, ImuMeasurement)
    assert repr(of(a, UwbMeasurement)) != repr(of(d, UwbMeasurement))


def test_rates_and_latency():
    s, out = run(10.0, uwb_dropout_prob=0.0)
    uwb, imu = of(out, UwbMeasurement), of(out, ImuMeasurement)
    assert len(of(out, ImuMeasurement)) == pytest.approx(1000, abs=2)
    assert len(of(out, EncoderMeasurement)) == pytest.approx(500, abs=2)
    assert len(of(out, PressureMeasurement)) == pytest.approx(500, abs=2)
    assert len(uwb) == pytest.approx(501 - 4, abs=2)  # the last ~75 ms have not arrived yet
    lat = np.array([t - m.t_s for t, m in out if isinstance(m, UwbMeasurement)])
    assert lat.min() >= 0.05 - 1e-3 and lat.max() <= 0.1 + 1e-3
    assert 0.07 < lat.mean() < 0.08
    # every record returned has been sampled no later than the poll that returned it
    assert all(m.t_s <= t + 1e-12 for t, m in out)
    assert imu[0].t_s == 0.0


def test_uwb_noise_outliers_quantisation():
    tr = Truth(psi_dot_rps=0.0)
    _, out = run(60.0, dt=0.01, truth=tr, uwb_outlier_prob=0.05, uwb_dropout_prob=0.0)
    uwb = of(out, UwbMeasurement)
    ex = np.array([m.x_m - tr.x_m for m in uwb])
    ey = np.array([m.y_m - tr.y_m for m in uwb])
    r = np.hypot(ex, ey)
    out_frac = np.mean(r > 0.4)
    assert 0.035 < out_frac < 0.065
    inl = r < 0.3
    assert np.std(ex[inl]) == pytest.approx(0.05, rel=0.1)
    assert np.std(ey[inl]) == pytest.approx(0.05, rel=0.1)
    assert np.allclose(np.array([m.x_m for m in uwb]) * 1000, np.round(np.array([m.x_m for m in uwb]) * 1000))
    assert all(m.sigma_m == 0.05 and math.isnan(m.vx_mps) for m in uwb)


def test_uwb_velocity_optional():
    tr = Truth(psi_rad=math.pi / 2, psi_dot_rps=0.0)
    _, out = run(10.0, dt=0.01, truth=tr, uwb_vel_enable=1)
    uwb = of(out, UwbMeasurement)
    assert np.mean([m.vy_mps for m in uwb]) == pytest.approx(0.055, abs=0.01)
    assert np.mean([m.vx_mps for m in uwb]) == pytest.approx(0.0, abs=0.01)


def test_uwb_blackout_scheduled_by_param_and_fault():
    _, out = run(10.0, dt=0.01, uwb_blackout_t_s=2.0, uwb_blackout_s=3.0)
    ts = np.array([m.t_s for m in of(out, UwbMeasurement)])
    assert not np.any((ts >= 2.0) & (ts < 5.0))
    assert np.any(ts < 2.0) and np.any(ts >= 5.0)
    _, out = run(10.0, dt=0.01, faults=[Fault("uwb_blackout", 6.0, 1.0), Fault("imu_blackout", 1.0, 0.5)])
    ts = np.array([m.t_s for m in of(out, UwbMeasurement)])
    assert not np.any((ts >= 6.0) & (ts < 7.0))
    ti = np.array([m.t_s for m in of(out, ImuMeasurement)])
    assert not np.any((ti >= 1.0) & (ti < 1.5))
    with pytest.raises(ValueError):
        Fault("uwb_blakout", 1.0)


def test_uwb_outlier_bursts_one_direction_per_burst():
    tr = Truth(psi_dot_rps=0.0)
    _, out = run(12.0, dt=0.01, truth=tr, uwb_outlier_prob=0.0, uwb_burst_t_s=2.0, uwb_burst_s=1.0,
                 uwb_burst_m=0.5, uwb_burst_n=3, uwb_burst_every_s=3.0)
    uwb = of(out, UwbMeasurement)
    t = np.array([m.t_s for m in uwb])
    d = np.array([(m.x_m - tr.x_m, m.y_m - tr.y_m) for m in uwb])
    r = np.hypot(d[:, 0], d[:, 1])
    dirs = []
    for a in (2.0, 5.0, 8.0):
        inb = (t >= a) & (t < a + 1.0)
        assert inb.sum() > 40 and np.all(np.abs(r[inb] - 0.5) < 0.25)
        u = d[inb] / r[inb, None]
        assert np.hypot(*u.mean(axis=0)) > 0.95  # one direction within a burst
        dirs.append(np.arctan2(u[:, 1].mean(), u[:, 0].mean()))
    assert np.ptp(np.unwrap(dirs)) > 0.1  # drawn afresh for each burst
    assert np.all(r[(t < 2.0) | ((t >= 3.0) & (t < 5.0)) | (t >= 9.0)] < 0.3)


def test_random_blackout_spells():
    s, out = run(200.0, dt=0.02, uwb_blackout_rate_hz=0.05, uwb_blackout_mean_s=2.0, uwb_dropout_prob=0.0)
    ts = np.array([m.t_s for m in of(out, UwbMeasurement)])
    gaps = np.diff(ts)
    long_gaps = gaps[gaps > 0.5]
    assert 3 <= len(long_gaps) <= 25  # ~10 spells expected


def test_imu_gravity_heading_and_gyro_bias_step():
    psi, g = math.radians(60.0), 9.81
    tr = Truth(psi_rad=psi, psi_dot_rps=0.0)
    s, out = run(20.0, dt=0.01, truth=tr, imu_truth_accel="kinematic", imu_gyro_step_t_s=10.0,
                 imu_gyro_step_rps=0.05, imu_gyro_brw_rps_rts=0.0)
    imu = of(out, ImuMeasurement)
    fx = np.mean([m.accel_x_mps2 for m in imu])
    fy = np.mean([m.accel_y_mps2 for m in imu])
    assert fx == pytest.approx(g * math.sin(psi), abs=0.08)
    assert fy == pytest.approx(g * math.cos(psi), abs=0.08)
    assert math.atan2(fx, fy) == pytest.approx(psi, abs=math.radians(0.5))
    before = np.mean([m.yaw_rate_rps for m in imu if m.t_s < 10.0])
    after = np.mean([m.yaw_rate_rps for m in imu if m.t_s >= 10.0])
    assert after - before == pytest.approx(0.05, abs=0.002)
    yaw = np.array([m.yaw_rad for m in imu])
    q = math.radians(0.01)
    assert np.allclose(yaw / q, np.round(yaw / q), atol=1e-6)
    assert abs(np.mean(yaw) - psi) < math.radians(6.0)  # within 3 sigma of the 2 deg accuracy
    # specific-force truth (the plant's PlantTruth) passes through
    tr2 = Truth(psi_rad=psi, ax_mps2=1.5, ay_mps2=-0.5)
    _, out2 = run(2.0, dt=0.01, truth=tr2, imu_acc_bias_sigma_mps2=0.0)
    imu2 = of(out2, ImuMeasurement)
    assert np.mean([m.accel_x_mps2 for m in imu2]) == pytest.approx(1.5, abs=0.01)
    # ceiling: no in-plane gravity
    _, out3 = run(2.0, dt=0.01, truth=Truth(psi_rad=psi), imu_truth_accel="kinematic", gamma_deg=90.0,
                  imu_acc_bias_sigma_mps2=0.0)
    imu3 = of(out3, ImuMeasurement)
    assert abs(np.mean([m.accel_x_mps2 for m in imu3])) < 0.01
    assert np.mean([m.accel_z_mps2 for m in imu3]) == pytest.approx(-g, abs=0.01)


def test_encoder_quantisation_and_mean():
    tr = Truth(omega1_rps=2.0, omega2_rps=-1.3)
    _, out = run(10.0, dt=0.001, truth=tr)
    enc = of(out, EncoderMeasurement)
    q = 2 * math.pi / (4680 * 0.02)
    w1 = np.array([m.omega1_rps for m in enc])
    assert np.allclose(w1 / q, np.round(w1 / q), atol=1e-6)
    assert np.mean(w1) == pytest.approx(2.0, abs=0.002)
    assert np.mean([m.omega2_rps for m in enc]) == pytest.approx(-1.3, abs=0.002)
    assert np.max(np.abs(w1 - 2.0)) <= q + 1e-9


def test_pressure_noise_and_freeze():
    _, out = run(10.0, dt=0.01, baro_freeze_t_s=5.0)
    p = of(out, PressureMeasurement)
    before = np.array([m.dp_pa for m in p if m.t_s < 5.0])
    after = np.array([m.dp_pa for m in p if m.t_s >= 5.0])
    assert np.std(before) == pytest.approx(2.0, rel=0.2)
    assert np.mean(before) == pytest.approx(3000.0, abs=0.5)
    assert len(after) > 200 and np.all(after == after[0])
