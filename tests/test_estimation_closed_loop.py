"""The EKF in the closed loop: the controllers drive the plant on the estimate.

Fault scenarios (sitl/scenarios/fault_*.toml, paper_straight with one fault each) must show
the estimator's health going DEGRADED and back with the estimate still usable; the paper's
scenarios must keep FLCT within 2 cm laterally (where it does) and the filter consistent:
its 3-dof pose NEES (x, y, psi at the output time) within the chi-square 95% band of the mean.
"""

import math
from functools import lru_cache

import numpy as np
import pytest
from scipy.stats import chi2

import sitl.companion_sim as companion_sim
import sitl.runner as runner
import sitl.world as world
from common.messages import Health
from common.angles import wrap_pi
from estimator.ekf import IB, Estimator
from sitl import scenario
from sitl.sensors import SensorSuite


def _run(name, **over):
    scn = scenario.load(name)
    p = scn.make_params().replace(estimator="ekf", **over)
    return runner.run(scn, p, keep_series=False)


@lru_cache(maxsize=None)
def run_cached(name, controller="flct", seed=1):
    return _run(name, controller=controller, seed=seed).metrics


def recorded_run(name, monkeypatch, **over):
    """A run with the truth, the estimate and the filter's bias recorded at every tick."""
    rec = {"truth": [], "est": [], "bias": [], "bias_true": []}
    sensors_seen = {}

    class RecSensors(SensorSuite):
        def poll(self, truth):
            sensors_seen["s"] = self
            rec["truth"].append(truth)
            return super().poll(truth)

    class RecEstimator(Estimator):
        def estimate(self):
            o = super().estimate()
            if len(rec["est"]) < len(rec["truth"]):
                rec["est"].append(o)
                rec["bias"].append(float(self.ekf.x[IB]))
                rec["bias_true"].append(sensors_seen["s"].gyro_bias_rps)
                rec["estimator"] = self
            return o

    monkeypatch.setattr(world, "SensorSuite", RecSensors)  # the simulated world's sensors
    monkeypatch.setattr(companion_sim, "Estimator", RecEstimator)  # the estimator aboard
    res = _run(name, **over)
    t = np.array([o.t_s for o in rec["est"]])
    pos = np.array([math.hypot(o.x_m - tr.x_m, o.y_m - tr.y_m) for o, tr in zip(rec["est"], rec["truth"])])
    psi = np.array([wrap_pi(o.psi_rad - tr.psi_rad) for o, tr in zip(rec["est"], rec["truth"])])
    health = np.array([int(o.health) for o in rec["est"]])
    return res, t, pos, psi, health, np.array(rec["bias"]), np.array(rec["bias_true"]), rec["estimator"]


def _events(res, word):
    return [(float(e.split(" s:")[0]), e) for e in res.metrics["estimator_events"] if word in e]


# --- faults -------------------------------------------------------------------------------
@pytest.mark.slow
def test_uwb_blackout_degrades_recovers_and_the_position_holds(monkeypatch):
    res, t, pos, _, health, *_ = recorded_run("fault_uwb_blackout", monkeypatch)
    p = scenario.load("fault_uwb_blackout").make_params()
    t0, t1 = p.uwb_blackout_t_s, p.uwb_blackout_t_s + p.uwb_blackout_s
    m = res.metrics
    assert m["completed"]
    deg = _events(res, "DEGRADED (uwb)")
    ok = _events(res, "OK")
    assert deg and t0 < deg[0][0] < t0 + 1.5, m["estimator_events"]
    assert any(t1 < te < t1 + 2.0 for te, _ in ok), m["estimator_events"]
    assert np.all(health[(t > t1 + 2.0)] == Health.OK)
    # position error: below 10 cm during and after, back to normal within 2 s
    after_start = t > 1.0
    assert pos[after_start].max() < 0.10
    assert pos[(t > t1 + 2.0)].max() < 0.03
    assert pos[(t > t0) & (t < t1 + 2.0)].max() < 0.10
    assert m["lateral_rms_tail_m"] <= 0.02


@pytest.mark.slow
def test_uwb_outlier_bursts_are_gated_and_tracking_holds(monkeypatch):
    res, t, pos, *_ = recorded_run("fault_uwb_outliers", monkeypatch)
    p = scenario.load("fault_uwb_outliers").make_params()
    m = res.metrics
    n_burst = p.uwb_burst_n * p.uwb_burst_s * p.uwb_rate_hz
    assert m["uwb_rejected"] > 0.9 * n_burst  # every burst sample (less dropouts), plus the 2% outliers
    assert m["completed"] and m["lateral_rms_tail_m"] <= 0.02
    # 0.5 m offsets move the estimate by less than its normal error (no reset: bursts < ekf_uwb_reset_s)
    bursts = np.zeros_like(t, bool)
    for k in range(p.uwb_burst_n):
        a = p.uwb_burst_t_s + k * p.uwb_burst_every_s
        bursts |= (t >= a) & (t < a + p.uwb_burst_s + 0.5)
    assert pos[bursts].max() < 0.025
    assert res.metrics["est_position_rmse_m"] <= 0.025
    assert _events(res, "DEGRADED (uwb)") and _events(res, "OK")


@pytest.mark.slow
def test_gyro_bias_step_is_flagged_and_followed(monkeypatch):
    res, t, pos, psi, health, b, b_true, e = recorded_run("fault_gyro_step", monkeypatch)
    p = scenario.load("fault_gyro_step").make_params()
    ts = p.imu_gyro_step_t_s
    assert np.abs(np.degrees(psi[t > 1.0])).max() < 1.0
    deg = _events(res, "DEGRADED (gyro)")
    assert deg and ts < deg[0][0] < ts + 5.0, res.metrics["estimator_events"]
    assert any(te > deg[0][0] for te, _ in _events(res, "OK"))
    assert e.stats["gyro_faults"] >= 1
    # the bias estimate follows the step (0.05 rad/s): it had 0.05 rad/s to go before the
    # reset, less than 0.015 after (the filter alone takes minutes: heading rate information
    # is weak under the heading random walk ekf_q_psi_rad_rts)
    late = t > ts + 5.0
    assert np.abs(b[late] - b_true[late]).max() < 0.015
    assert res.metrics["lateral_rms_tail_m"] <= 0.02


def test_gauge_freeze_is_detected_and_the_run_completes(monkeypatch):
    res, t, pos, psi, health, *_ , e = recorded_run("fault_baro_freeze", monkeypatch)
    p = scenario.load("fault_baro_freeze").make_params()
    deg = _events(res, "DEGRADED (baro)")
    t0 = p.baro_freeze_t_s
    assert deg and t0 < deg[0][0] < t0 + 1.0, res.metrics["estimator_events"]
    assert any(te > t0 + p.baro_freeze_s for te, _ in _events(res, "OK"))
    assert not e.baro_frozen  # moving again at the end
    assert res.metrics["completed"] and not res.metrics["detached"]


# --- closed loop on the estimate ------------------------------------------------------------
@pytest.mark.slow
def test_flct_and_pid_on_the_estimate_settle_on_the_line():
    """Both settle on the EKF. The PID, tuned on the EKF (sitl/tuning.py), has the lower
    tail (0.72 mm against FLCT's 2.41 mm, measured); FLCT settles about as soon (13.5 s
    against 14.0 s), so neither is asserted to beat the other."""
    flct, pid = run_cached("paper_straight"), run_cached("paper_straight", "pid")
    assert flct["lateral_rms_tail_m"] <= 0.02 and pid["lateral_rms_tail_m"] <= 0.02
    assert flct["converged"] and pid["converged"] and not pid["slid"]
    assert flct["est_position_rmse_m"] <= 0.025 and flct["est_heading_rmse_deg"] <= 1.0


@pytest.mark.slow
def test_flct_on_the_estimate_tracks_the_circle_within_2_cm():
    # sideslip_learning = 'auto' does not learn s0 from the EKF's vy (drawn from the same
    # sideslip model): learning from it left the circle by 3-4 cm.
    assert run_cached("paper_circle")["lateral_rms_tail_m"] <= 0.02


def test_estimate_accuracy_on_the_circle():
    m = run_cached("paper_circle")
    assert m["est_position_rmse_m"] <= 0.025
    assert m["est_heading_rmse_deg"] <= 1.0


# Consistency. The per-tick NEES samples are strongly correlated: position errors over ~1 s
# (integrated autocorrelation of the NEES series 0.6-1.3 s), the heading error over the whole
# run (the accelerometer's turn-on bias and the IMU yaw's 60 s error are constants within a
# run). The spread of the per-run means says how many independent samples a run holds:
# var(mean) = 6 / N_eff for a 3-dof chi-square, and 8 seeds gave a standard deviation of 1.8
# on paper_straight (N_eff ~ 2) and 0.55 on paper_circle (N_eff ~ 20). We take N_eff = 2 per
# run for both (the smaller: the band is then as wide as the straight line's run-to-run spread).
NEES_SEEDS = (0, 1, 2, 3)
N_EFF_PER_RUN = 2


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper_straight", "paper_circle"])
def test_pose_nees_mean_within_chi2_band(name):
    per_run = [run_cached(name, seed=s)["nees_mean"] for s in NEES_SEEDS]
    n = N_EFF_PER_RUN * len(per_run)
    lo, hi = chi2.ppf([0.025, 0.975], 3 * n) / n
    mean = float(np.mean(per_run))
    assert lo <= mean <= hi, (mean, lo, hi, per_run)
