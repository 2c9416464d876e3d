"""Declared parameters of the sensor models (sitl/sensors.py) and of the estimator.

Same style as companion/params.py (ParamSpec: name, default, unit, range, group, doc);
the names are prefixed uwb_, imu_, enc_, baro_ (sensors) and ekf_ (estimator) so they
can be merged into the main table unchanged. Until they are, ``resolve()`` reads a
value from any params-like object (companion.params.Params, a mapping, a namespace)
and falls back to the default declared here.

Fault times use -1 for "not scheduled". Sources: "LinkTrack" is the Nooploop
LinkTrack datasheet / NLink protocol, "INS" the SC-INS-100D4 datasheet, "PX4" and
"AP" are PX4 EKF2 and ArduPilot EKF3 defaults (docs/field-notes.md section 3),
"chosen" means ours, with the reason.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any, Mapping

from companion.params import ParamSpec


def _p(name, default, unit, lo, hi, group, doc, choices=()):
    return ParamSpec(name, default, unit, lo, hi, group, doc, tuple(choices))


_D = math.radians

SENSOR_SPECS: tuple[ParamSpec, ...] = (
    # --- UWB tag (Nooploop LinkTrack) -------------------------------------------------
    _p("uwb_rate_hz", 50.0, "Hz", 0.1, 200.0, "sensors",
       "UWB tag position rate. LinkTrack tags run up to 200 Hz; 50 Hz is the chosen default."),
    _p("uwb_sigma_m", 0.05, "m", 0.0, 2.0, "sensors",
       "White position noise per axis (1 sigma). LinkTrack's 'typical 2D accuracy 10 cm' read "
       "as roughly a 2-sigma radius: 5 cm per axis."),
    _p("uwb_quant_m", 0.001, "m", 0.0, 0.1, "sensors", "Position quantisation: NLink int24 / 1000 m."),
    _p("uwb_latency_s", 0.075, "s", 0.0, 1.0, "sensors",
       "Mean delay from the position's time stamp to its arrival. LinkTrack ~50-100 ms."),
    _p("uwb_latency_jitter_s", 0.025, "s", 0.0, 1.0, "sensors",
       "Half-width of the uniform jitter on the delay (default gives 50-100 ms)."),
    _p("uwb_dropout_prob", 0.01, "-", 0.0, 1.0, "sensors", "Probability that one sample is lost. Chosen."),
    _p("uwb_outlier_prob", 0.02, "-", 0.0, 1.0, "sensors",
       "Probability of a multipath outlier per sample. Field notes use 2%."),
    _p("uwb_outlier_m", 0.5, "m", 0.0, 10.0, "sensors",
       "Outlier magnitude: offset of uwb_outlier_m x U(1, 2) in a random direction. Chosen."),
    _p("uwb_blackout_rate_hz", 0.0, "1/s", 0.0, 10.0, "sensors",
       "Rate of random blackout spells (Poisson). 0 = none; schedule spells explicitly instead."),
    _p("uwb_blackout_mean_s", 2.0, "s", 0.0, 600.0, "sensors", "Mean length of a random blackout spell (exponential)."),
    _p("uwb_blackout_t_s", -1.0, "s", -1.0, 1e6, "sensors", "Start of a scheduled UWB blackout, -1 = none."),
    _p("uwb_blackout_s", 3.0, "s", 0.0, 1e6, "sensors", "Length of the scheduled UWB blackout."),
    _p("uwb_vel_enable", 0, "-", 0, 1, "sensors", "1: the tag also reports its velocity (TagFrame0 vel)."),
    _p("uwb_vel_sigma_mps", 0.05, "m/s", 0.0, 5.0, "sensors", "White noise on the reported velocity per axis. Chosen."),
    _p("uwb_report_sigma", 1, "-", 0, 1, "sensors",
       "1: fill UwbMeasurement.sigma_m with the device accuracy estimate (eop, 1 cm steps)."),
    # --- IMU (SC-INS-100D4) -------------------------------------------------------------
    _p("imu_rate_hz", 100.0, "Hz", 1.0, 1000.0, "sensors", "IMU output rate. Chosen: the control rate."),
    _p("imu_latency_s", 0.005, "s", 0.0, 1.0, "sensors", "IMU delay (serial link). Chosen."),
    _p("imu_dropout_prob", 0.0, "-", 0.0, 1.0, "sensors", "Probability that one IMU sample is lost."),
    _p("imu_yaw_sigma_rad", _D(0.2), "rad", 0.0, 1.0, "sensors", "White noise of the IMU's yaw output. Chosen."),
    _p("imu_yaw_bias_sigma_rad", _D(1.5), "rad", 0.0, 1.0, "sensors",
       "Slow yaw error (first-order Gauss-Markov, stationary sigma). With the white part this is "
       "the INS's '2 deg yaw accuracy'."),
    _p("imu_yaw_bias_tau_s", 60.0, "s", 0.1, 1e6, "sensors", "Correlation time of the slow yaw error. Chosen."),
    _p("imu_yaw_quant_rad", _D(0.01), "rad", 0.0, 0.1, "sensors", "Yaw resolution 0.01 deg. INS."),
    _p("imu_gyro_sigma_rps", 0.003, "rad/s", 0.0, 1.0, "sensors",
       "Gyro white noise per sample (0.0003 rad/s/sqrt(Hz) at 100 Hz). Chosen: MEMS class."),
    _p("imu_gyro_bias0_sigma_rps", 0.005, "rad/s", 0.0, 1.0, "sensors", "Turn-on gyro bias, 1 sigma (0.3 deg/s). Chosen."),
    _p("imu_gyro_brw_rps_rts", 1e-4, "rad/s/sqrt(s)", 0.0, 1.0, "sensors", "Gyro bias random walk. Chosen."),
    _p("imu_gyro_quant_rps", _D(0.01), "rad/s", 0.0, 0.1, "sensors", "Gyro resolution 0.01 deg/s. INS."),
    _p("imu_gyro_step_t_s", -1.0, "s", -1.0, 1e6, "sensors", "Time of a scheduled gyro bias step fault, -1 = none."),
    _p("imu_gyro_step_rps", 0.02, "rad/s", -10.0, 10.0, "sensors", "Size of the scheduled gyro bias step."),
    _p("imu_acc_sigma_mps2", 0.02, "m/s^2", 0.0, 10.0, "sensors", "Accelerometer white noise per sample and axis. Chosen."),
    _p("imu_acc_bias_sigma_mps2", 0.02, "m/s^2", 0.0, 10.0, "sensors", "Accelerometer turn-on bias per axis, 1 sigma (2 mg: 0.12 deg of heading from gravity, like a 0.1-0.2 deg tilt accuracy of an INS of this class). Chosen."),
    _p("imu_truth_accel", "specific_force", "-", None, None, "sensors",
       "What the truth's ax_mps2/ay_mps2 hold: 'specific_force' (gravity included, what an "
       "accelerometer reads: sitl/plant.py's PlantTruth) or 'kinematic' (body acceleration "
       "only: the IMU model subtracts gravity, f = a - g_body).", ("specific_force", "kinematic")),
    _p("imu_acc_quant_mps2", 0.001, "m/s^2", 0.0, 1.0, "sensors", "Accelerometer resolution. Chosen."),
    # --- sprocket encoders --------------------------------------------------------------
    _p("enc_rate_hz", 50.0, "Hz", 1.0, 1000.0, "sensors", "Encoder speed rate. Chosen."),
    _p("enc_counts_per_rev", 4680, "-", 1, 10**7, "sensors",
       "Counts per sprocket revolution: 13-line Hall encoder x 4 edges x 1:90 gearbox. Chosen. "
       "Speed = count difference over the sample interval, so it is quantised to "
       "2 pi / (cpr dt)."),
    _p("enc_latency_s", 0.0, "s", 0.0, 1.0, "sensors", "Encoder delay."),
    _p("enc_dropout_prob", 0.0, "-", 0.0, 1.0, "sensors", "Probability that one encoder sample is lost."),
    # --- chamber pressure gauge -----------------------------------------------------------
    _p("baro_rate_hz", 50.0, "Hz", 1.0, 1000.0, "sensors", "Pressure gauge rate. Chosen."),
    _p("baro_sigma_pa", 2.0, "Pa", 0.0, 1000.0, "sensors",
       "White noise of dp. The datasheet's '0.2 Pa accuracy' is implausible; noise at the Pa level "
       "(field notes section 3)."),
    _p("baro_quant_pa", 0.2, "Pa", 0.0, 100.0, "sensors", "Resolution: the datasheet's 0.2 Pa read as resolution."),
    _p("baro_latency_s", 0.01, "s", 0.0, 1.0, "sensors", "Gauge delay. Chosen."),
    _p("baro_freeze_t_s", -1.0, "s", -1.0, 1e6, "sensors",
       "Start of a scheduled freeze fault (the gauge repeats its last value), -1 = none."),
    _p("baro_freeze_s", 1e6, "s", 0.0, 1e6, "sensors", "Length of the scheduled freeze (default: to the end)."),
)

ESTIMATOR_SPECS: tuple[ParamSpec, ...] = (
    _p("ekf_delay_s", 0.1, "s", 0.0, 1.0, "estimator",
       "Fusion horizon lag: measurements are buffered and fused in time-stamp order at "
       "t - ekf_delay_s, then an output predictor carries the state to t (PX4 EKF2 / AP EKF3 "
       "design). Must cover the largest sensor delay (UWB 100 ms). 0 fuses on arrival."),
    _p("ekf_late_max_s", 0.5, "s", 0.0, 10.0, "estimator",
       "A measurement older than the horizon is fused at the horizon (counted as 'late'); "
       "older than the horizon by more than this it is dropped."),
    _p("ekf_max_dt_s", 0.02, "s", 0.001, 1.0, "estimator", "Longest single prediction step."),
    _p("ekf_buffer_len", 400, "-", 10, 100000, "estimator", "Measurement buffer size; the oldest are dropped beyond it."),
    _p("ekf_q_accel_mps2", 0.03, "m/s^2/sqrt(Hz)", 0.0, 100.0, "estimator",
       "Process noise: white forward acceleration driving v. Chosen (covers 0.24 g "
       "braking only slowly; the encoders carry fast speed changes)."),
    _p("ekf_q_yaw_acc_rps2", 0.05, "rad/s^2/sqrt(Hz)", 0.0, 100.0, "estimator",
       "Process noise: white yaw acceleration driving psi_dot. Chosen."),
    _p("ekf_q_psi_rad_rts", 0.03, "rad/sqrt(s)", 0.0, 10.0, "estimator",
       "Heading random walk. Stands for the slowly varying errors of the heading references "
       "that the filter does not carry as states (accelerometer bias: 2 mg is 0.12 deg; "
       "vibration; the IMU yaw's slow error), so P does not shrink below them: it keeps "
       "the heading sigma near 0.17 deg on a vertical wall. Chosen by the NEES test at the "
       "full sensor models (pose NEES mean 3.1-3.8 over 8 runs; 0.015 gave 4.0-5.1)."),
    _p("ekf_vy_sigma_mps", 0.01, "m/s", 1e-5, 10.0, "estimator",
       "Stationary sigma of the lateral speed state (Gauss-Markov): vy = s0 psi_dot, 0.014 m/s "
       "for s0 = -0.07 m on the 0.375 m circle. Chosen by measurement: position RMSE on that "
       "skidding circle 0.5-0.6 cm (0.02: 0.7-0.9 cm; no vy state: 5.6 cm)."),
    _p("ekf_vy_tau_s", 10.0, "s", 0.01, 1e4, "estimator", "Correlation time of the lateral speed state. Chosen (as above)."),
    _p("ekf_q_pos_mps", 0.001, "m/s/sqrt(Hz)", 0.0, 10.0, "estimator",
       "Process noise on X, Y: what the model still leaves out (tag vibration, wall "
       "unevenness). Chosen."),
    _p("ekf_q_gyro_bias_rps_rts", 1e-4, "rad/s/sqrt(s)", 0.0, 1.0, "estimator", "Gyro bias random walk (matches imu_gyro_brw_rps_rts)."),
    _p("ekf_uwb_sigma_m", 0.05, "m", 0.001, 10.0, "estimator",
       "UWB noise per axis assumed by the filter; the device's sigma_m is used if larger."),
    _p("ekf_uwb_sigma_floor_m", 0.02, "m", 0.0, 10.0, "estimator",
       "Floor on the UWB noise (AP floors Nooploop at 0.1 m; ours is lower because the test "
       "bench reports 5 cm)."),
    _p("ekf_uwb_gate_chi2", 11.83, "-", 0.1, 1000.0, "estimator",
       "Mahalanobis gate on the 2-D UWB innovation: chi-square(2) at 99.73% ('3 sigma'). PX4 and "
       "AP gate position at 5 sigma (chi2 = 25 per axis)."),
    _p("ekf_uwb_reset_s", 2.0, "s", 0.1, 1e4, "estimator",
       "Every UWB sample rejected for this long (while samples keep arriving): reset position "
       "to the UWB and inflate P, like PX4's reset on innovation-check timeout."),
    _p("ekf_uwb_use_vel", 0, "-", 0, 1, "estimator", "1: fuse the tag's velocity when it reports one."),
    _p("ekf_uwb_vel_sigma_mps", 0.05, "m/s", 0.001, 10.0, "estimator", "UWB velocity noise per axis assumed by the filter."),
    _p("ekf_uwb_timeout_s", 1.0, "s", 0.05, 100.0, "estimator",
       "No UWB fused for this long: health DEGRADED ('not aiding after about 1 s', PX4/AP)."),
    _p("ekf_imu_timeout_s", 0.2, "s", 0.01, 100.0, "estimator", "No IMU sample for this long: DEGRADED."),
    _p("ekf_enc_timeout_s", 0.2, "s", 0.01, 100.0, "estimator", "No encoder sample for this long: DEGRADED."),
    _p("ekf_yaw_sigma_rad", _D(2.0), "rad", 1e-4, 3.2, "estimator", "IMU yaw noise assumed by the filter: the 2 deg accuracy."),
    _p("ekf_yaw_gate_chi2", 16.0, "-", 0.1, 1000.0, "estimator", "Gate on the yaw innovation (chi-square 1 dof, 4 sigma)."),
    _p("ekf_gyro_sigma_rps", 0.003, "rad/s", 1e-6, 10.0, "estimator", "Gyro noise per sample assumed by the filter."),
    _p("ekf_acc_sigma_mps2", 0.03, "m/s^2", 1e-4, 10.0, "estimator",
       "Noise of the in-plane specific force assumed by the heading-from-gravity update (sensor "
       "noise plus unmodelled acceleration); heading noise = this / (g cos gamma)."),
    _p("ekf_acc_min_cos", 0.25, "-", 0.0, 1.0, "estimator",
       "Heading from gravity is skipped when |cos gamma| is below this (the in-plane gravity "
       "g cos gamma is too small to define a direction: near-horizontal surfaces, |gamma| > 75.5 deg)."),
    _p("ekf_acc_mag_tol", 0.2, "-", 0.0, 10.0, "estimator",
       "Heading from gravity is skipped when the in-plane specific force (centripetal part removed) "
       "differs from g cos gamma by more than this fraction (bumps, hard braking)."),
    _p("ekf_acc_gate_chi2", 16.0, "-", 0.1, 1000.0, "estimator", "Gate on the gravity-heading innovation (4 sigma)."),
    _p("ekf_enc_scale", 1.0, "-", 0.5, 1.5, "estimator",
       "Fixed ratio ground speed / track speed r(w1+w2)/2, i.e. 1 - slip. Fixed, not a state: "
       "see estimator/ekf.py."),
    _p("ekf_enc_sigma_mps", 0.003, "m/s", 1e-5, 10.0, "estimator",
       "Encoder speed noise assumed by the filter (quantisation 2 pi r / (cpr dt) / sqrt(6) "
       "~ 0.7 mm/s, plus slip variation)."),
    _p("ekf_enc_slip_frac", 0.05, "-", 0.0, 1.0, "estimator",
       "Relative slip uncertainty added to the encoder noise: sigma^2 += (frac v)^2. Wong's law "
       "gives up to ~7% slip heading up at the set-point pressure."),
    _p("ekf_init_pos_sigma_m", 0.1, "m", 1e-4, 100.0, "estimator", "Initial position sigma per axis."),
    _p("ekf_init_psi_sigma_rad", _D(5.0), "rad", 1e-4, 4.0, "estimator", "Initial heading sigma."),
    _p("ekf_init_v_sigma_mps", 0.05, "m/s", 1e-5, 10.0, "estimator", "Initial forward speed sigma."),
    _p("ekf_init_w_sigma_rps", 0.05, "rad/s", 1e-5, 10.0, "estimator", "Initial yaw rate sigma."),
    _p("ekf_init_bias_sigma_rps", 0.01, "rad/s", 1e-6, 1.0, "estimator", "Initial gyro bias sigma."),
    _p("ekf_fail_pos_sigma_m", 0.5, "m", 0.001, 100.0, "estimator", "Position sigma beyond which health is FAILED."),
    _p("ekf_fail_psi_sigma_rad", _D(20.0), "rad", 1e-3, 4.0, "estimator", "Heading sigma beyond which health is FAILED."),
    _p("ekf_baro_freeze_n", 25, "-", 2, 100000, "estimator",
       "This many identical consecutive dp samples flag the gauge as frozen (noise at the Pa "
       "level makes exact repeats rare)."),
)

ALL_SPECS: tuple[ParamSpec, ...] = SENSOR_SPECS + ESTIMATOR_SPECS
SPEC_BY_NAME: dict[str, ParamSpec] = {s.name: s for s in ALL_SPECS}
assert len(SPEC_BY_NAME) == len(ALL_SPECS), "duplicate parameter name"

# Robot and wall parameters these modules read from the main table (companion.params).
_MAIN_DEFAULTS = {"g": 9.81, "gamma_deg": 0.0, "r": 0.027, "B": 0.3}


def resolve(params_like: Any = None, **overrides: Any) -> SimpleNamespace:
    """A flat namespace of every sensor/estimator parameter plus g, gamma_deg, r, B.

    Values come from ``overrides``, else ``params_like`` (attribute or mapping key), else
    the declared default; each is checked against its ParamSpec.
    """
    out: dict[str, Any] = {}
    names = list(SPEC_BY_NAME) + list(_MAIN_DEFAULTS)
    for name in overrides:
        if name not in SPEC_BY_NAME and name not in _MAIN_DEFAULTS:
            raise ValueError(f"unknown parameter {name!r}")
    for name in names:
        if name in overrides:
            v = overrides[name]
        elif isinstance(params_like, Mapping) and name in params_like:
            v = params_like[name]
        elif params_like is not None and not isinstance(params_like, Mapping) and hasattr(params_like, name):
            v = getattr(params_like, name)
        else:
            v = SPEC_BY_NAME[name].default if name in SPEC_BY_NAME else _MAIN_DEFAULTS[name]
        if name in SPEC_BY_NAME:
            v = SPEC_BY_NAME[name].check(v)
        out[name] = v
    return SimpleNamespace(**out)
