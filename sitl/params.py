"""Parameters of the simulated world alone: the sensor models (sitl/sensors.py) and the
plant's numerics. A robot has none of these.

Prefixed uwb_, imu_, enc_, baro_. Fault times use -1 for "not scheduled". "LinkTrack" is the
Nooploop LinkTrack datasheet / NLink protocol, "INS" the SC-INS-100D4 datasheet.
"""

from __future__ import annotations

import math

from common.params import Params, param, register

_D = math.radians


def _check(p: Params) -> None:
    if p.plant_rate_hz < p.ctrl_rate_hz:
        raise ValueError("parameter 'plant_rate_hz' must be at least 'ctrl_rate_hz'")


SIM_SPECS = register((
    # --- simulation ---------------------------------------------------------------------
    param("plant_rate_hz", 1000.0, "Hz", 100.0, 20000.0, "sim", "Plant integration rate."),
    param("contact_points", 20, "-", 4, 200, "sim", "Contact elements per track in the plant's friction integral."),
    param("slip_eps_mps", 0.001, "m/s", 1e-6, 0.1, "sim",
       "Velocity regularisation of the plant's Coulomb friction; sets the creep of a parked robot."),
    param("seed", 1, "-", 0, 2**31 - 1, "sim", "Random seed of a run."),
    # --- UWB tag (Nooploop LinkTrack) -------------------------------------------------
    param("uwb_rate_hz", 50.0, "Hz", 0.1, 200.0, "sensors",
       "UWB tag position rate. LinkTrack tags run up to 200 Hz; 50 Hz is the chosen default."),
    param("uwb_sigma_m", 0.05, "m", 0.0, 2.0, "sensors",
       "White position noise per axis (1 sigma). LinkTrack's 'typical 2D accuracy 10 cm' read "
       "as roughly a 2-sigma radius: 5 cm per axis."),
    param("uwb_quant_m", 0.001, "m", 0.0, 0.1, "sensors", "Position quantisation: NLink int24 / 1000 m."),
    param("uwb_latency_s", 0.075, "s", 0.0, 1.0, "sensors",
       "Mean delay from the position's time stamp to its arrival. LinkTrack ~50-100 ms."),
    param("uwb_latency_jitter_s", 0.025, "s", 0.0, 1.0, "sensors",
       "Half-width of the uniform jitter on the delay (default gives 50-100 ms)."),
    param("uwb_dropout_prob", 0.01, "-", 0.0, 1.0, "sensors", "Probability that one sample is lost. Chosen."),
    param("uwb_outlier_prob", 0.02, "-", 0.0, 1.0, "sensors",
       "Probability of a multipath outlier per sample. docs/clients.md section 3 uses 2%."),
    param("uwb_outlier_m", 0.5, "m", 0.0, 10.0, "sensors",
       "Outlier magnitude: offset of uwb_outlier_m x U(1, 2) in a random direction. Chosen."),
    param("uwb_blackout_rate_hz", 0.0, "1/s", 0.0, 10.0, "sensors",
       "Rate of random blackout spells (Poisson). 0 = none; schedule spells explicitly instead."),
    param("uwb_blackout_mean_s", 2.0, "s", 0.0, 600.0, "sensors", "Mean length of a random blackout spell (exponential)."),
    param("uwb_blackout_t_s", -1.0, "s", -1.0, 1e6, "sensors", "Start of a scheduled UWB blackout, -1 = none."),
    param("uwb_blackout_s", 3.0, "s", 0.0, 1e6, "sensors", "Length of the scheduled UWB blackout."),
    param("uwb_burst_t_s", -1.0, "s", -1.0, 1e6, "sensors",
       "Start of scheduled bursts of outliers (multipath): every sample of a burst is moved by "
       "uwb_burst_m in one direction, drawn per burst. -1 = none."),
    param("uwb_burst_s", 0.5, "s", 0.0, 1e6, "sensors", "Length of each outlier burst."),
    param("uwb_burst_m", 0.5, "m", 0.0, 100.0, "sensors", "Offset of the samples in an outlier burst."),
    param("uwb_burst_n", 1, "-", 1, 10000, "sensors", "Number of outlier bursts."),
    param("uwb_burst_every_s", 4.0, "s", 0.0, 1e6, "sensors", "Period of the outlier bursts."),
    param("uwb_vel_enable", 0, "-", 0, 1, "sensors", "1: the tag also reports its velocity (TagFrame0 vel)."),
    param("uwb_vel_sigma_mps", 0.05, "m/s", 0.0, 5.0, "sensors", "White noise on the reported velocity per axis. Chosen."),
    param("uwb_report_sigma", 1, "-", 0, 1, "sensors",
       "1: fill UwbMeasurement.sigma_m with the device accuracy estimate (eop, 1 cm steps)."),
    # --- IMU (SC-INS-100D4) -------------------------------------------------------------
    param("imu_latency_s", 0.005, "s", 0.0, 1.0, "sensors", "IMU delay (serial link). Chosen."),
    param("imu_dropout_prob", 0.0, "-", 0.0, 1.0, "sensors", "Probability that one IMU sample is lost."),
    param("imu_yaw_sigma_rad", _D(0.2), "rad", 0.0, 1.0, "sensors", "White noise of the IMU's yaw output. Chosen."),
    param("imu_yaw_bias_sigma_rad", _D(1.5), "rad", 0.0, 1.0, "sensors",
       "Slow yaw error (first-order Gauss-Markov, stationary sigma). With the white part this is "
       "the INS's '2 deg yaw accuracy'."),
    param("imu_yaw_bias_tau_s", 60.0, "s", 0.1, 1e6, "sensors", "Correlation time of the slow yaw error. Chosen."),
    param("imu_yaw_quant_rad", _D(0.01), "rad", 0.0, 0.1, "sensors", "Yaw resolution 0.01 deg. INS."),
    param("imu_gyro_sigma_rps", 0.003, "rad/s", 0.0, 1.0, "sensors",
       "Gyro white noise per sample (0.0003 rad/s/sqrt(Hz) at 100 Hz). Chosen: MEMS class."),
    param("imu_gyro_bias0_sigma_rps", 0.005, "rad/s", 0.0, 1.0, "sensors", "Turn-on gyro bias, 1 sigma (0.3 deg/s). Chosen."),
    param("imu_gyro_brw_rps_rts", 1e-4, "rad/s/sqrt(s)", 0.0, 1.0, "sensors", "Gyro bias random walk. Chosen."),
    param("imu_gyro_quant_rps", _D(0.01), "rad/s", 0.0, 0.1, "sensors", "Gyro resolution 0.01 deg/s. INS."),
    param("imu_gyro_step_t_s", -1.0, "s", -1.0, 1e6, "sensors", "Time of a scheduled gyro bias step fault, -1 = none."),
    param("imu_gyro_step_rps", 0.02, "rad/s", -10.0, 10.0, "sensors", "Size of the scheduled gyro bias step."),
    param("imu_acc_sigma_mps2", 0.02, "m/s^2", 0.0, 10.0, "sensors", "Accelerometer white noise per sample and axis. Chosen."),
    param("imu_acc_bias_sigma_mps2", 0.02, "m/s^2", 0.0, 10.0, "sensors", "Accelerometer turn-on bias per axis, 1 sigma (2 mg: 0.12 deg of heading from gravity, like a 0.1-0.2 deg tilt accuracy of an INS of this class). Chosen."),
    param("imu_truth_accel", "specific_force", "-", None, None, "sensors",
       "What the truth's ax_mps2/ay_mps2 hold: 'specific_force' (gravity included, what an "
       "accelerometer reads: sitl/plant.py's PlantTruth) or 'kinematic' (body acceleration "
       "only: the IMU model subtracts gravity, f = a - g_body).", ("specific_force", "kinematic")),
    param("imu_acc_quant_mps2", 0.001, "m/s^2", 0.0, 1.0, "sensors", "Accelerometer resolution. Chosen."),
    # --- sprocket encoders --------------------------------------------------------------
    param("enc_counts_per_rev", 4680, "-", 1, 10**7, "sensors",
       "Counts per sprocket revolution: 13-line Hall encoder x 4 edges x 1:90 gearbox. Chosen. "
       "Speed = count difference over the sample interval, so it is quantised to "
       "2 pi / (cpr dt)."),
    param("enc_latency_s", 0.0, "s", 0.0, 1.0, "sensors", "Encoder delay."),
    param("enc_dropout_prob", 0.0, "-", 0.0, 1.0, "sensors", "Probability that one encoder sample is lost."),
    # --- chamber pressure gauge -----------------------------------------------------------
    param("baro_rate_hz", 50.0, "Hz", 1.0, 1000.0, "sensors", "Pressure gauge rate. Chosen."),
    param("baro_sigma_pa", 2.0, "Pa", 0.0, 1000.0, "sensors",
       "White noise of dp. The datasheet's '0.2 Pa accuracy' is implausible; noise at the Pa level "
       "(docs/clients.md section 3)."),
    param("baro_quant_pa", 0.2, "Pa", 0.0, 100.0, "sensors", "Resolution: the datasheet's 0.2 Pa read as resolution."),
    param("baro_latency_s", 0.01, "s", 0.0, 1.0, "sensors", "Gauge delay. Chosen."),
    param("baro_freeze_t_s", -1.0, "s", -1.0, 1e6, "sensors",
       "Start of a scheduled freeze fault (the gauge repeats its last value), -1 = none."),
    param("baro_freeze_s", 1e6, "s", 0.0, 1e6, "sensors", "Length of the scheduled freeze (default: to the end)."),
), _check)
