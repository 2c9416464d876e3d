"""The estimator's parameters (ekf_*, and the rates it expects of the IMU and the encoders),
registered with the others (common/params.py), and ``resolve`` to build a set of them.

"PX4" and "AP" in the sources are PX4 EKF2 and ArduPilot EKF3 defaults.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

from common.params import Params, param, register, specs

_D = math.radians

ESTIMATOR_SPECS = register((
    # --- IMU (SC-INS-100D4) -------------------------------------------------------------
    param("imu_rate_hz", 100.0, "Hz", 1.0, 1000.0, "sensors", "IMU output rate. Chosen: the control rate."),
    # --- sprocket encoders --------------------------------------------------------------
    param("enc_rate_hz", 50.0, "Hz", 1.0, 1000.0, "sensors", "Encoder speed rate. Chosen."),
    # --- chamber pressure gauge -----------------------------------------------------------
    param("ekf_delay_s", 0.1, "s", 0.0, 1.0, "estimator",
       "Fusion horizon lag: measurements are buffered and fused in time-stamp order at "
       "t - ekf_delay_s, then an output predictor carries the state to t (PX4 EKF2 / AP EKF3 "
       "design). Must cover the largest sensor delay (UWB 100 ms). 0 fuses on arrival."),
    param("ekf_late_max_s", 0.5, "s", 0.0, 10.0, "estimator",
       "A measurement older than the horizon is fused at the horizon (counted as 'late'); "
       "older than the horizon by more than this it is dropped."),
    param("ekf_max_dt_s", 0.02, "s", 0.001, 1.0, "estimator", "Longest single prediction step."),
    param("ekf_buffer_len", 400, "-", 10, 100000, "estimator", "Measurement buffer size; the oldest are dropped beyond it."),
    param("ekf_q_accel_mps2", 0.03, "m/s^2/sqrt(Hz)", 0.0, 100.0, "estimator",
       "Process noise: white forward acceleration driving v. Chosen (covers 0.24 g "
       "braking only slowly; the encoders carry fast speed changes)."),
    param("ekf_q_yaw_acc_rps2", 0.05, "rad/s^2/sqrt(Hz)", 0.0, 100.0, "estimator",
       "Process noise: white yaw acceleration driving psi_dot. Chosen."),
    param("ekf_q_psi_rad_rts", 0.03, "rad/sqrt(s)", 0.0, 10.0, "estimator",
       "Heading random walk. Stands for the slowly varying errors of the heading references "
       "that the filter does not carry as states (accelerometer bias: 2 mg is 0.12 deg; "
       "vibration; the IMU yaw's slow error), so P does not shrink below them: it keeps "
       "the heading sigma near 0.17 deg on a vertical wall. Chosen by the NEES test at the "
       "full sensor models (pose NEES mean 3.1-3.8 over 8 runs; 0.015 gave 4.0-5.1)."),
    param("ekf_vy_sigma_mps", 0.0015, "m/s", 1e-5, 10.0, "estimator",
       "Lateral speed state (Gauss-Markov, on top of the sideslip model): its floor sigma. "
       "The model's residual against sitl/plant.py on the line (psi_dot ~ 0): 0.8-1.4 mm/s."),
    param("ekf_vy_s0_sigma_m", 0.025, "m", 0.0, 1.0, "estimator",
       "Error of the sideslip model's s0 (centre-of-rotation shift): adds (this x psi_dot)^2 "
       "to the vy state's variance. On the 0.375 m circle (psi_dot 0.2-0.3 rad/s) the "
       "residual is 5-8 mm/s, i.e. 2-3 cm of s0."),
    param("ekf_vy_tau_s", 4.0, "s", 0.01, 1e4, "estimator",
       "Correlation time of the lateral speed state (the sideslip model's residual against the "
       "plant in closed loop: 0.4-4 s)."),
    param("ekf_vy_model_gain", 0.88, "-", 0.0, 2.0, "estimator",
       "Gain on the sideslip model vy = s0 psi_dot (estimator/ekf.py SideslipModel, the "
       "friction balance of companion/model.py s0_balance); 0 = no model (vy is the state "
       "alone). 0.88: least squares against sitl/plant.py in closed loop (circle and line).", mav_id="EKF_VY_MDL_GAIN"),
    param("ekf_q_pos_mps", 0.001, "m/s/sqrt(Hz)", 0.0, 10.0, "estimator",
       "Process noise on X, Y: what the model still leaves out (tag vibration, wall "
       "unevenness). Chosen."),
    param("ekf_q_gyro_bias_rps_rts", 1e-4, "rad/s/sqrt(s)", 0.0, 1.0, "estimator", "Gyro bias random walk (matches imu_gyro_brw_rps_rts)."),
    param("ekf_uwb_sigma_m", 0.05, "m", 0.001, 10.0, "estimator",
       "UWB noise per axis assumed by the filter; the device's sigma_m is used if larger."),
    param("ekf_uwb_sigma_floor_m", 0.02, "m", 0.0, 10.0, "estimator",
       "Floor on the UWB noise (AP floors Nooploop at 0.1 m; ours is lower because the test "
       "bench reports 5 cm).", mav_id="EKF_UWB_SIG_MIN"),
    param("ekf_uwb_gate_chi2", 11.83, "-", 0.1, 1000.0, "estimator",
       "Mahalanobis gate on the 2-D UWB innovation: chi-square(2) at 99.73% ('3 sigma'). PX4 and "
       "AP gate position at 5 sigma (chi2 = 25 per axis).", mav_id="EKF_UWB_GATE"),
    param("ekf_uwb_reset_s", 2.0, "s", 0.1, 1e4, "estimator",
       "Every UWB sample rejected for this long (while samples keep arriving): reset position "
       "to the UWB and inflate P, like PX4's reset on innovation-check timeout."),
    param("ekf_uwb_use_vel", 0, "-", 0, 1, "estimator", "1: fuse the tag's velocity when it reports one."),
    param("ekf_uwb_vel_sigma_mps", 0.05, "m/s", 0.001, 10.0, "estimator", "UWB velocity noise per axis assumed by the filter.", mav_id="EKF_UWB_VEL_SIG"),
    param("ekf_uwb_timeout_s", 1.0, "s", 0.05, 100.0, "estimator",
       "No UWB fused for this long: health DEGRADED ('not aiding after about 1 s', PX4/AP)."),
    param("ekf_imu_timeout_s", 0.2, "s", 0.01, 100.0, "estimator", "No IMU sample for this long: DEGRADED."),
    param("ekf_enc_timeout_s", 0.2, "s", 0.01, 100.0, "estimator", "No encoder sample for this long: DEGRADED."),
    param("ekf_yaw_sigma_rad", _D(0.3), "rad", 1e-4, 3.2, "estimator",
       "White noise of the IMU yaw assumed by the filter (0.2 deg white in the sensor model, "
       "plus quantisation and margin); its slow error is the yaw bias state."),
    param("ekf_yaw_bias_sigma_rad", _D(1.5), "rad", 1e-5, 3.2, "estimator",
       "IMU yaw slow error, a Gauss-Markov state (with the white part: the INS's 2 deg). "
       "Fusing the yaw as white 2 deg noise at 100 Hz averaged its slow error away on paper "
       "and let it pull the heading wherever gravity was weighted down (manoeuvres).", mav_id="EKF_YAW_BIAS_SIG"),
    param("ekf_yaw_bias_tau_s", 60.0, "s", 0.1, 1e6, "estimator", "Correlation time of the IMU yaw slow error."),
    param("ekf_yaw_gate_chi2", 16.0, "-", 0.1, 1000.0, "estimator", "Gate on the yaw innovation (chi-square 1 dof, 4 sigma).", mav_id="EKF_YAW_GATE"),
    param("ekf_gyro_sigma_rps", 0.003, "rad/s", 1e-6, 10.0, "estimator", "Gyro noise per sample assumed by the filter."),
    param("ekf_acc_sigma_mps2", 0.03, "m/s^2", 1e-4, 10.0, "estimator",
       "Noise of the in-plane specific force assumed by the heading-from-gravity update (sensor "
       "noise plus unmodelled acceleration); heading noise = this / (g cos gamma)."),
    param("ekf_acc_min_cos", 0.25, "-", 0.0, 1.0, "estimator",
       "Heading from gravity is skipped when |cos gamma| is below this (the in-plane gravity "
       "g cos gamma is too small to define a direction: near-horizontal surfaces, |gamma| > 75.5 deg)."),
    param("ekf_acc_mag_tol", 0.2, "-", 0.0, 10.0, "estimator",
       "Heading from gravity is skipped when the in-plane specific force (centripetal part removed) "
       "differs from g cos gamma by more than this fraction (bumps, hard braking)."),
    param("ekf_acc_dist_gain", 0.65, "-", 0.0, 100.0, "estimator",
       "Heading from gravity: noise added for unmodelled acceleration, gain x the running mean "
       "of (|f| - g cos gamma)^2 (the part along gravity, seen in the magnitude, stands for the "
       "part across it). Measured against sitl/plant.py in closed loop: the across part is "
       "0.12-0.31 of the along part in power and correlated over tens of ms (x 2.3-5 on the "
       "equivalent white noise): 0.6-0.7 on the line and the circle.", mav_id="EKF_ACC_DIST_GN"),
    param("ekf_acc_dist_tau_s", 0.3, "s", 0.01, 100.0, "estimator",
       "Time constant of that running mean."),
    param("ekf_acc_gate_chi2", 16.0, "-", 0.1, 1000.0, "estimator", "Gate on the gravity-heading innovation (4 sigma).", mav_id="EKF_ACC_GATE"),
    param("ekf_enc_scale", 1.0, "-", 0.5, 1.5, "estimator",
       "Calibration of the encoder speed r(w1+w2)/2 (sprocket radius error). Track slip is "
       "not in it: that is the slip prior (ekf_slip_*) and state."),
    param("ekf_enc_sigma_mps", 0.003, "m/s", 1e-5, 10.0, "estimator",
       "Encoder speed noise assumed by the filter (quantisation 2 pi r / (cpr dt) / sqrt(6) "
       "~ 0.7 mm/s, plus slip variation)."),
    param("ekf_enc_slip_frac", 0.05, "-", 0.0, 1.0, "estimator",
       "Relative slip uncertainty added to the encoder noise: sigma^2 += (frac v)^2. Wong's law "
       "gives up to ~7% slip heading up at the set-point pressure.", mav_id="EKF_ENC_SLIP_FR"),
    param("ekf_slip_mean", 0.02, "-", -0.5, 0.5, "estimator",
       "Track slip prior, constant part: the encoders read (1 + i) times the ground speed, "
       "i(psi) = ekf_slip_mean + ekf_slip_sin cos(gamma) sin(psi) + a state (ekf_slip_sigma). "
       "Wong's law: slip grows with the traction the tracks deliver (seal drag and rolling "
       "resistance here, gravity in the sin term)."),
    param("ekf_slip_sin", 0.06, "-", -0.5, 0.5, "estimator",
       "Track slip prior, the part from gravity along the track (heading up +, down -)."),
    param("ekf_slip_sigma", 0.04, "-", 1e-5, 1.0, "estimator",
       "Stationary sigma of the slip state (Gauss-Markov): what the prior misses (turning, "
       "accelerating, pressure)."),
    param("ekf_slip_tau_s", 5.0, "s", 0.01, 1e4, "estimator", "Correlation time of the slip state."),
    param("ekf_init_pos_sigma_m", 0.1, "m", 1e-4, 100.0, "estimator", "Initial position sigma per axis.", mav_id="EKF_INIT_POS"),
    param("ekf_init_psi_sigma_rad", _D(5.0), "rad", 1e-4, 4.0, "estimator", "Initial heading sigma.", mav_id="EKF_INIT_PSI"),
    param("ekf_init_v_sigma_mps", 0.05, "m/s", 1e-5, 10.0, "estimator", "Initial forward speed sigma.", mav_id="EKF_INIT_V"),
    param("ekf_init_w_sigma_rps", 0.05, "rad/s", 1e-5, 10.0, "estimator", "Initial yaw rate sigma.", mav_id="EKF_INIT_W"),
    param("ekf_init_bias_sigma_rps", 0.01, "rad/s", 1e-6, 1.0, "estimator", "Initial gyro bias sigma.", mav_id="EKF_INIT_BIAS"),
    param("ekf_fail_pos_sigma_m", 0.5, "m", 0.001, 100.0, "estimator", "Position sigma beyond which health is FAILED.", mav_id="EKF_FAIL_POS"),
    param("ekf_fail_psi_sigma_rad", _D(20.0), "rad", 1e-3, 4.0, "estimator", "Heading sigma beyond which health is FAILED.", mav_id="EKF_FAIL_PSI"),
    param("ekf_nis_tau_s", 1.0, "s", 0.01, 100.0, "estimator",
       "Time constant of the heading consistency monitor (running mean of the gravity heading's "
       "normalised squared innovation, 1 when consistent)."),
    param("ekf_nis_warn", 6.0, "-", 1.0, 1000.0, "estimator",
       "Health DEGRADED ('heading') while that running mean exceeds this: the heading "
       "references and the gyro disagree (a gyro bias step, a magnetised or bumped IMU)."),
    param("ekf_gyro_check_s", 2.0, "s", 0.1, 100.0, "estimator",
       "Window of the gyro consistency check (integrated gyro against the heading from gravity).", mav_id="EKF_GYR_CHK_S"),
    param("ekf_gyro_check_avg", 20, "-", 1, 10000, "estimator",
       "Samples averaged at each end of the window.", mav_id="EKF_GYR_CHK_AVG"),
    param("ekf_gyro_check_rad", 0.015, "rad", 1e-4, 3.2, "estimator",
       "Floor on the drift over the window that makes the gyro inconsistent (0.015 rad in "
       "1.8 s: a bias error of 0.008 rad/s).", mav_id="EKF_GYR_CHK_RAD"),
    param("ekf_gyro_check_sigma", 4.0, "-", 0.5, 100.0, "estimator",
       "Gyro check threshold in sigmas of the drift the filter expects.", mav_id="EKF_GYR_CHK_SIG"),
    param("ekf_gyro_check_corr", 10.0, "-", 1.0, 1000.0, "estimator",
       "Inflation of the averaged gravity-heading noise in the gyro check for its correlation "
       "(tens of ms against 10 ms samples: 2-5; margin for manoeuvres).", mav_id="EKF_GYR_CHK_CORR"),
    param("ekf_gyro_fail_rps", 0.5, "rad/s", 0.01, 100.0, "estimator",
       "Gyro plainly wrong (health FAILED 'gyro', the gyro out of the filter): the heading it "
       "integrates parts from the heading from gravity faster than this over ekf_gyro_fail_s. "
       "Chosen: 100x the turn-on bias sigma (0.005 rad/s), twice the fastest turn of the shipped "
       "scenarios (0.25 rad/s on the paper circle); smaller steps are the slow check's (DEGRADED, "
       "bias re-learned).", mav_id="EKF_GYR_FAIL_RPS"),
    param("ekf_gyro_fail_s", 0.2, "s", 0.02, 10.0, "estimator",
       "Sliding window of that check. Chosen: a 10 rad/s step crosses the threshold within "
       "3-4 samples; the gravity heading's noise over it stays a fraction of the 0.1 rad floor.", mav_id="EKF_GYR_FAIL_S"),
    param("ekf_gyro_fail_sigma", 10.0, "-", 1.0, 1000.0, "estimator",
       "That threshold is also at least this many sigmas of the two gravity headings it "
       "compares (their noise grows with the unmodelled acceleration in manoeuvres). Chosen: "
       "'plainly' wrong, far beyond the gate's 4 sigma.", mav_id="EKF_GYR_FAIL_SIG"),
    param("ekf_gyro_fail_n", 3, "-", 1, 1000, "estimator",
       "Consecutive gravity samples beyond the threshold before the gyro has failed (one bumped "
       "accelerometer sample is not a gyro fault). 30 ms at 100 Hz.", mav_id="EKF_GYR_FAIL_N"),
    param("ekf_gyro_out_gate_rps", 1.5, "rad/s", 0.01, 100.0, "estimator",
       "The output predictor skips a gyro sample further than this from the filter's yaw rate "
       "(a gyro failing, before the gross check has its ekf_gyro_fail_n samples). Chosen: 2.5x "
       "the largest such difference of the shipped scenarios on the plant (0.59 rad/s; 99.9% "
       "under 0.51), so it never acts on a sound gyro.", mav_id="EKF_GYR_OUT_GATE"),
    param("ekf_gyro_fail_clear_s", 2.0, "s", 0.0, 1000.0, "estimator",
       "The gyro is taken back once it has agreed with gravity this long (a transient). Chosen.", mav_id="EKF_GYR_FAIL_CLR"),
    param("ekf_odo_check_s", 4.0, "s", 0.5, 1000.0, "estimator",
       "Window of the UWB-against-encoders check: the displacement of the fused UWB fixes against "
       "the encoders' dead reckoning (health FAILED 'position'). Chosen: long enough for the "
       "averaged fixes' noise (3 cm) to be small against a robot's 0.2 m at 0.055 m/s.", mav_id="EKF_ODO_CHK_S"),
    param("ekf_odo_check_avg", 5, "-", 1, 1000, "estimator",
       "Fused UWB fixes averaged at each end of that window (0.1 s at the tag's 50 Hz).", mav_id="EKF_ODO_CHK_AVG"),
    param("ekf_odo_fail_m", 0.15, "m", 0.001, 100.0, "estimator",
       "Floor of the disagreement over the window that makes UWB and the encoders inconsistent "
       "(a stuck encoder at 0.055 m/s: 0.22 m in 4 s; outlier bursts are rejected fixes and do "
       "not count). Chosen.", mav_id="EKF_ODO_FAIL_M"),
    param("ekf_odo_fail_frac", 0.5, "-", 0.0, 10.0, "estimator",
       "Plus this fraction of the dead-reckoned distance: the track slip the prior and state "
       "miss (measured on the plant: the PID weaving up the wall drives its tracks 40% faster "
       "than the ground, 0.6 of the threshold at 0.25; all shipped scenarios under 0.5 of it).", mav_id="EKF_ODO_FAIL_FR"),
    param("ekf_odo_fail_sigma", 4.0, "-", 1.0, 1000.0, "estimator",
       "The threshold is also at least this many sigmas of the averaged fixes' noise (with "
       "ekf_uwb_sigma_m: 3 cm, below the floor).", mav_id="EKF_ODO_FAIL_SIG"),
    param("ekf_uwb_fail_resets", 2, "-", 1, 1000, "estimator",
       "This many position resets to UWB (each after ekf_uwb_reset_s of nothing but rejected "
       "fixes) within ekf_uwb_fail_window_s: UWB and the dead reckoning keep parting, FAILED "
       "'position'. One reset is a multipath spell; two in a row are not noise.", mav_id="EKF_UWB_FAIL_RST"),
    param("ekf_uwb_fail_window_s", 10.0, "s", 1.0, 1e4, "estimator",
       "Window of that count.", mav_id="EKF_UWB_FAIL_WIN"),
    param("ekf_baro_freeze_n", 25, "-", 2, 100000, "estimator",
       "This many identical consecutive dp samples flag the gauge as frozen (noise at the Pa "
       "level makes exact repeats rare).", mav_id="EKF_BARO_FRZ_N"),
))


def resolve(params_like: Any = None, **overrides: Any) -> Params:
    """A Params with ``overrides`` applied on top of ``params_like`` (a Params, a flat
    mapping of parameter names, or None for the defaults). Unknown names and values out
    of range are refused, naming the parameter."""
    names = {s.name for s in specs()}
    if params_like is None:
        base = Params()
    elif isinstance(params_like, Params):
        base = params_like
    elif isinstance(params_like, Mapping):
        base = Params(**{k: v for k, v in params_like.items() if k in names})
    else:
        base = Params(**{n: getattr(params_like, n) for n in names if hasattr(params_like, n)})
    return base.replace(**overrides) if overrides else base


def waiting_for_restart(running: Params | None, new: Params) -> list[str]:
    """The estimator's parameters whose new value waits for a restart: the estimator is built
    once, with derived constants, from ``running`` (None: no estimator, nothing waits)."""
    if running is None:
        return []
    return [s.name for s in ESTIMATOR_SPECS if getattr(running, s.name) != getattr(new, s.name)]
