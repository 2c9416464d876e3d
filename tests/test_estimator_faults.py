"""A sensor plainly wrong makes the estimator FAILED, and the companion then stops the robot
on the wall, attached (issue 11, part 7).

- EKF level (estimator/monitors.py): GyroFailCheck (gyro against the heading from gravity)
  and OdometryCheck (UWB against the track encoders) on the kinematic trajectories of
  tests/test_ekf.py, sensors from sitl/sensors.py;
- companion level: a 10 rad/s gyro bias step injected into the simulated world mid-mission
  (SimWorld.inject), the estimator failsafe (fs_ekf_action 'stop') on the plant;
- no false alarm: shipped scenarios on the EKF with the default sensors' noise, outliers and
  dropouts (and more dropouts than the defaults) never report FAILED.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.messages import EncoderMeasurement, Health, UwbMeasurement
from companion.mavlink import modes
from companion.params import Params
from estimator.monitors import health
from estimator.process import NX
from mission.items import home_item, waypoint_wall
from sitl import runner, scenario
from sitl.companion_sim import build_companion
from sitl.sensors import Fault
from test_ekf import simulate  # the kinematic truth, the sensors and the estimator at 100 Hz

STEP_T = 5.0

#: the plant events after which the robot is not where its controller has it
ENDING = {"slid", "tipped", "detached"}


def _first(t, mask):
    idx = np.flatnonzero(mask)
    return t[idx[0]] if idx.size else None


# --- EKF level: the gyro ------------------------------------------------------------------
@pytest.mark.parametrize("kind,step,within", [("line", 10.0, 0.1), ("circle", -10.0, 0.1), ("line", 1.0, 0.2)])
def test_a_gyro_step_far_beyond_its_noise_fails_at_once(kind, step, within):
    t, err, hl, _, e = simulate(kind, seed=21, T=8.0, faults=(Fault("gyro_bias_step", STEP_T, value=step),))
    assert np.all(hl[t < STEP_T] != Health.FAILED)
    t_fail = _first(t, hl == Health.FAILED)
    assert t_fail is not None and t_fail - STEP_T < within  # the requirement is 1 s
    assert np.all(hl[t >= t_fail] == Health.FAILED)  # a step that stays: the gyro stays out
    assert e.health() == (Health.FAILED, ("gyro",)) and e.gyro_failed
    assert e.stats["gyro_failures"] == 1
    # the bad samples never reached the state (the output predictor skipped them too): the
    # heading stays on gravity and the IMU yaw; a 1 rad/s step needs 0.13 s to show, and the
    # horizon took 30 ms of it (the output's heading 6 deg off for two ticks)
    psi_err = np.degrees(np.abs(err[:, 2]))
    assert psi_err[t > 1.0].max() < (1.5 if abs(step) >= 5.0 else 8.0)
    assert psi_err[t > t_fail + 0.05].max() < 1.5
    assert np.hypot(err[t > 1.0, 0], err[t > 1.0, 1]).max() < 0.05


def test_the_gyro_is_out_of_the_filter_while_it_has_failed_and_back_when_it_agrees():
    faults = (Fault("gyro_bias_step", STEP_T, value=10.0), Fault("gyro_bias_step", STEP_T + 1.0, value=-10.0))
    t, err, hl, _, e = simulate("line", seed=22, T=STEP_T + 5.0, faults=faults)
    failed = hl == Health.FAILED
    assert failed[(t > STEP_T + 0.1) & (t < STEP_T + 1.0)].all()
    t_back = _first(t, (t > STEP_T + 1.0) & ~failed)
    clear_s = e.p.ekf_gyro_fail_clear_s
    assert t_back is not None and STEP_T + 1.0 + clear_s - 0.1 < t_back < STEP_T + 1.0 + clear_s + 0.5
    assert not e.gyro_failed and hl[-1] != Health.FAILED
    n_fused = e.stats["gyro_fused"]
    assert n_fused < (STEP_T + 5.0) * 100 - 2.5 * 100  # out for about 3 s
    assert np.degrees(np.abs(err[t > 1.0, 2])).max() < 1.5


@pytest.mark.parametrize("step", [0.05, 0.2])
def test_a_small_gyro_step_is_the_slow_checks_degraded_never_failed(step):
    t, _, hl, _, e = simulate("line", seed=16, T=12.0, faults=(Fault("gyro_bias_step", STEP_T, value=step),))
    assert not np.any(hl == Health.FAILED)
    assert e.stats["gyro_failures"] == 0 and e.stats["gyro_faults"] >= 1


@pytest.mark.slow
def test_default_sensors_never_fail_on_the_kinematic_trajectories():
    for kind, seed in (("line", 1), ("circle", 2), ("circle", 3)):
        *_, hl, _, e = simulate(kind, seed=seed, T=30.0, sens=dict(imu_dropout_prob=0.05, enc_dropout_prob=0.05))
        assert not np.any(hl == Health.FAILED), (kind, seed)
        assert e.gyro_fail.max_ratio < 0.5 and e.odo.max_ratio < 0.7, (kind, e.gyro_fail.max_ratio, e.odo.max_ratio)


def test_gyro_fail_check_alone_on_synthetic_samples():
    """GyroFailCheck on samples made by hand: the robot turning at 0.2 rad/s, gravity turning
    with it; the gyro agrees, then reads 10 rad/s more, then agrees again."""
    from estimator.filter import UnicycleEKF
    from estimator.monitors import GyroFailCheck
    from estimator.params import resolve
    p = resolve(None)
    ekf = UnicycleEKF()
    ekf.x = np.zeros(NX)
    chk = GyroFailCheck(p, ekf)
    g = p.g * math.cos(math.radians(p.gamma_deg))
    events = []
    for k in range(600):
        t = 0.01 * k
        psi = 0.2 * t
        bias = 10.0 if 2.0 <= t < 2.5 else 0.0
        ev = chk.step(t, 0.2 + bias, g * math.sin(psi), g * math.cos(psi))
        if ev:
            events.append((round(t, 2), ev))
    n = p.ekf_gyro_fail_n
    assert [e for _, e in events] == ["failed", "cleared"]
    assert events[0][0] == pytest.approx(2.01 + 0.01 * (n - 1))  # the first bad sample's rate counts at 2.01
    assert 2.5 + p.ekf_gyro_fail_clear_s <= events[1][0] <= 2.5 + p.ekf_gyro_fail_s + p.ekf_gyro_fail_clear_s + 0.02


def test_odometry_check_alone():
    from estimator.monitors import OdometryCheck
    from estimator.params import resolve
    p = resolve(None)
    chk = OdometryCheck(p)
    for k in range(int((3 * p.ekf_odo_check_s + 0.1) * 50)):  # UWB at 50 Hz, encoders at 50 Hz, 0.05 m/s along X
        t = 0.02 * k
        v = 0.05 if t < 2 * p.ekf_odo_check_s else 0.0  # then the encoders stick at zero
        chk.enc(t, v, 0.0, 0.0)
        chk.fix(t, 0.05 * t, 0.0, 0.05 ** 2)
        if t < 2 * p.ekf_odo_check_s - 0.1:
            assert not chk.failed, t
    assert chk.failed and chk.failed_odo
    chk2 = OdometryCheck(p)
    for t in (1.0, 5.0):
        chk2.reset(t, 0.0, 0.0, 0.05 ** 2)
    assert chk2.failed and not chk2.failed_odo  # two resets within ekf_uwb_fail_window_s
    chk2.age(5.0 + p.ekf_uwb_fail_window_s - 3.0)
    assert not chk2.failed  # the first aged out


# --- EKF level: UWB against the encoders --------------------------------------------------
def test_stuck_encoders_against_uwb_fail_position():
    def stuck(m):
        if isinstance(m, EncoderMeasurement) and m.t_s >= STEP_T:
            return EncoderMeasurement(m.t_s, 0.0, 0.0)
        return m
    t, _, hl, _, e = simulate("line", seed=23, T=STEP_T + 12.0, hook=stuck)
    assert np.all(hl[t < STEP_T] != Health.FAILED)
    t_fail = _first(t, hl == Health.FAILED)
    assert t_fail is not None and t_fail < STEP_T + 2 * e.p.ekf_odo_check_s + 0.5
    assert "position" in e.health()[1]


def test_a_uwb_offset_that_lasts_fails_position_through_its_resets():
    def offset(m):
        if isinstance(m, UwbMeasurement) and m.t_s >= STEP_T:
            return UwbMeasurement(m.t_s, m.x_m + 0.4 * math.sin(m.t_s), m.y_m + 0.5, sigma_m=m.sigma_m)
        return m
    t, _, hl, _, e = simulate("line", seed=24, T=STEP_T + 12.0, hook=offset)
    assert np.all(hl[t < STEP_T] != Health.FAILED)
    assert np.any(hl[t > STEP_T] == Health.FAILED) and e.stats["uwb_resets"] >= 1


def test_uwb_outlier_bursts_shorter_than_the_reset_are_not_a_failure():
    sens = dict(uwb_burst_t_s=STEP_T, uwb_burst_s=1.5, uwb_burst_m=0.5, uwb_burst_n=3, uwb_burst_every_s=4.0)
    t, _, hl, _, e = simulate("line", seed=25, T=STEP_T + 14.0, sens=sens)
    assert not np.any(hl == Health.FAILED) and e.stats["uwb_resets"] == 0
    assert np.any(hl == Health.DEGRADED)  # 'uwb': nothing fused for 1 s


def test_health_reports_the_failed_sensors():
    p = Params()
    P = np.eye(NX) * 1e-4
    fresh = (("uwb", 1.0, 1.0), ("imu", 1.0, 0.2), ("enc", 1.0, 0.2))
    assert health(p, 1.0, P, fresh, 1.0, False, False, ("gyro",)) == (Health.FAILED, ("gyro",))
    assert health(p, 1.0, P, fresh, 1.0, False, False, ("gyro", "position")) == \
        (Health.FAILED, ("gyro", "position"))
    assert health(p, 1.0, P, fresh, 1.0, False, False) == (Health.OK, ())


# --- companion level: the robot stops on the wall -------------------------------------------
def _flying():
    app = build_companion(Params(), None)
    p = app.params
    app.vehicle.mission._store([home_item(p), waypoint_wall(1, 1.0, 2.0, p)])
    assert app.set_mode(modes.AUTO) is None and app.arm(True, False) is None
    return app


def _ticks(app, s):
    for _ in range(int(round(s * app.params.ctrl_rate_hz))):
        app.tick()


def test_a_10_rad_s_gyro_step_mid_mission_stops_the_robot_on_the_wall_attached():
    app = _flying()
    p = app.params
    _ticks(app, 3.0)
    assert app.hw.cmd[0] != 0.0 and app.sample.estimate.health != Health.FAILED  # driving
    t0 = app.hw.now()
    app.hw.world.inject(Fault("gyro_bias_step", t0, value=10.0))
    start = app.hw.plant.truth()
    t_fail = None
    for _ in range(int(6.0 * p.ctrl_rate_hz)):
        app.tick()
        if t_fail is None and app.sample.estimate.health == Health.FAILED:
            t_fail = app.sample.t_s
            assert app.hw.cmd[0] == 0.0 and app.hw.cmd[1] == 0.0  # tracks stopped at once
    assert t_fail is not None and t_fail - t0 < 1.0
    # the estimator failsafe acted after its persistence: HOLD, full suction
    assert app.mode is modes.HOLD and [f.name for f in app.failsafes.active] == ["ekf"]
    assert app.hw.cmd == (0.0, 0.0, p.fan_max_rpm)
    end = app.hw.plant.truth()
    assert not ENDING & set(app.hw.plant.events), app.hw.plant.events  # on the wall
    assert math.hypot(end.x_m - start.x_m, end.y_m - start.y_m) < 0.02
    assert abs(end.psi_rad - start.psi_rad) < math.radians(3.0)
    assert end.dp_pa > app.dp_min_pa and min(end.fn1_n, end.fn2_n) > 0.0
    # and the estimate did not follow the gyro round the clock
    assert abs(app.sample.estimate.psi_rad - end.psi_rad) < math.radians(3.0)
    app.close()


# --- no false alarm on the shipped scenarios ----------------------------------------------
@pytest.mark.parametrize("name,over", [
    ("paper_circle", {}),
    ("paper_straight", {"imu_dropout_prob": 0.05, "enc_dropout_prob": 0.05, "uwb_dropout_prob": 0.1}),
])
def test_ordinary_noise_and_dropouts_never_fail_the_estimator_on_a_mission(name, over):
    scn = scenario.load(name)
    p = scn.make_params().replace(estimator="ekf", **over)
    m = runner.run(scn, p, keep_series=False).metrics
    assert m["completed"] and not (m["slid"] or m["detached"] or m["tipped"])
    assert not [e for e in m["estimator_events"] if "FAILED" in e], m["estimator_events"]
    assert "ekf" not in m["failsafes"]
