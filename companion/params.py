"""Every parameter of the robot, its wall, its controllers and the simulated world,
declared once: name, unit, default, physical range and where the default comes from.

The same table feeds TOML overrides, ``--set name=value`` on the command line, the
MAVLink parameter protocol and the metadata of every log. A wrong name or a value
outside its range is refused with a message that names it.

Sources: "T2" is Table 2 of Zhang et al., Sensors 2024, 24(1), 144; "paper" is its
text; "chosen" means the paper gives no value and the default is ours, with the
reason in the description.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float | int | str
    unit: str
    lo: float | None  # inclusive physical lower bound, None = unbounded
    hi: float | None  # inclusive physical upper bound
    group: str
    doc: str
    choices: tuple[str, ...] = ()  # for choice parameters (default is a str)

    @property
    def kind(self) -> type:
        if self.choices:
            return str
        return type(self.default)

    def check(self, value: Any) -> float | int | str:
        """Return the value converted to this parameter's kind, or raise ValueError."""
        if self.choices:
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                idx = int(value)
                if idx != value or not 0 <= idx < len(self.choices):
                    raise ValueError(f"parameter {self.name!r}: index {value!r} is not one of "
                                     f"0..{len(self.choices) - 1} ({', '.join(self.choices)})")
                return self.choices[idx]
            if not isinstance(value, str) or value not in self.choices:
                raise ValueError(f"parameter {self.name!r}: {value!r} is not one of "
                                 f"{', '.join(self.choices)}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            if isinstance(value, str):
                try:
                    value = float(value)
                except ValueError:
                    raise ValueError(f"parameter {self.name!r}: {value!r} is not a number") from None
            else:
                raise ValueError(f"parameter {self.name!r}: {value!r} is not a number")
        if not math.isfinite(value):
            raise ValueError(f"parameter {self.name!r}: {value!r} is not finite")
        if self.kind is int:
            if value != int(value):
                raise ValueError(f"parameter {self.name!r}: {value!r} is not an integer")
            value = int(value)
        else:
            value = float(value)
        if self.lo is not None and value < self.lo:
            raise ValueError(f"parameter {self.name!r}: {value} {self.unit} is below its physical "
                             f"range [{self.lo}, {self.hi}]")
        if self.hi is not None and value > self.hi:
            raise ValueError(f"parameter {self.name!r}: {value} {self.unit} is above its physical "
                             f"range [{self.lo}, {self.hi}]")
        return value


def _p(name, default, unit, lo, hi, group, doc, choices=()):
    return ParamSpec(name, default, unit, lo, hi, group, doc, tuple(choices))


SPECS: tuple[ParamSpec, ...] = (
    # --- robot geometry and mass (Table 2) -------------------------------------------
    _p("m", 2.73, "kg", 0.1, 100.0, "robot", "Robot mass. T2."),
    _p("Iz", 0.0383, "kg m^2", 1e-4, 10.0, "robot", "Yaw inertia about the wall normal. T2."),
    _p("l", 0.28, "m", 0.02, 2.0, "robot", "Track contact length. T2."),
    _p("B", 0.3, "m", 0.02, 2.0, "robot", "Tread: distance between track centre lines. T2."),
    _p("H", 0.116, "m", 0.0, 1.0, "robot", "Height of the centre of mass above the wall. T2."),
    _p("b", 0.045, "m", 0.005, 0.5, "robot", "Track width. T2 (not used by the model)."),
    _p("l1", 0.193, "m", 0.01, 2.0, "robot", "Suction chamber length. T2."),
    _p("l2", 0.179, "m", 0.01, 2.0, "robot", "Suction chamber width. T2."),
    _p("d", 0.03, "m", 0.0, 0.5, "robot", "Width of the sealing edge. T2."),
    _p("r", 0.027, "m", 0.005, 0.5, "robot", "Sprocket pitch radius. T2."),
    _p("n_support", 5, "-", 2, 50, "robot",
       "Support wheels per track, used by the tipping condition of eq. 35. Chosen: the paper "
       "does not give it; 5 is typical of a 0.28 m track (docs/model.md section 5)."),
    _p("seal_ratio", 0.0, "-", 0.0, 100.0, "robot",
       "k_s = Fp / F_delta, chamber force over seal-edge force. 0 means geometric: the pressure "
       "falls linearly across the edge, F_delta = dp((l1+l2)d + 4d^2/3), k_s = 2.795 for T2. "
       "Not the safety factor Ks."),
    _p("g", 9.81, "m/s^2", 1.0, 30.0, "robot", "Gravitational acceleration."),
    # --- wall and track-wall interaction (Table 2) -----------------------------------
    _p("gamma_deg", 0.0, "deg", -90.0, 90.0, "wall",
       "Wall inclination from the vertical: 0 vertical wall, +90 ceiling, -90 floor. The paper "
       "does not give it; its experiments are on a vertical wall."),
    _p("mu", 0.57, "-", 0.01, 2.0, "wall", "Track-wall friction coefficient (longitudinal). T2."),
    _p("mu_delta", 0.28, "-", 0.0, 2.0, "wall", "Seal-wall friction coefficient (longitudinal). T2."),
    _p("mu_f", 0.0263, "-", 0.0, 0.5, "wall", "Rolling resistance coefficient of a track. T2."),
    _p("mu_t", 0.388, "-", 0.01, 2.0, "wall", "Track-wall lateral friction coefficient. T2."),
    _p("mu_delta_t", 0.224, "-", 0.0, 2.0, "wall", "Seal-wall lateral friction coefficient. T2."),
    _p("K_shear", 0.01, "m", 1e-4, 0.5, "wall", "Shear deformation modulus of Wong's track law. T2."),
    _p("K_shear_lat", 0.001, "m", 1e-5, 0.5, "wall",
       "Lateral shear deformation modulus (plant only). The paper treats lateral resistance as "
       "Coulomb friction (its F_y and M_r); Wong's theory with K_shear sideways makes a robot "
       "heading sideways on a vertical wall crab about 5 deg under its weight. Chosen: 1 mm, "
       "near-Coulomb (crab about 0.5 deg); set it to K_shear for Wong's isotropic reading."),
    # --- safety analysis (section 2.3, 3.1) ------------------------------------------
    _p("Ks", 2.0, "-", 1.0, 10.0, "safety", "Pressure safety factor: set-point = Ks dp_min. T2."),
    _p("a_max_g", 0.24, "g", 0.0, 2.0, "safety",
       "Longitudinal acceleration the safe pressure must support, in g. Paper 2.3."),
    _p("dp_min_form", "summed", "-", None, None, "safety",
       "Traction condition of dp_min: 'summed' is the paper's summed-traction form; 'per_track' "
       "requires the lighter track alone to carry its share (docs/model.md section 5).",
       ("summed", "per_track")),
    _p("pressure_setpoint", "paper", "-", None, None, "safety",
       "'paper': Ks dp_min(psi, gamma) with worst-case acceleration at every instant. "
       "'traction': Ks times the pressure that covers the traction the trajectory controller "
       "asks for now (plus a_min_g), never below the static conditions times Ks.",
       ("paper", "traction")),
    _p("turn_pressure_floor", "mean", "-", None, None, "safety",
       "Set-point floor while the reference turns (arcs, circles, pivots). 'mean': at least Ks "
       "times the mean of dp_min over all headings, so the chamber does not dip where only the "
       "steering condition binds: there the tracks' lateral friction use reached 0.6 and the "
       "sideslip of a skid turn is least predictable (paper circle: settling 30.7 -> 7.5 s for "
       "6% more fan effort, docs/design.md). 'off': the set-point rule alone (the paper's). Ours.",
       ("mean", "off")),
    _p("traction_margin", 1.25, "-", 1.0, 10.0, "safety",
       "With pressure_setpoint='traction': factor on the pressure the traction asked now needs "
       "(the paper's Ks = 2 stays on the static conditions). Chosen: covers the one-tick lag "
       "of the asked forces and a 20% error in mu."),
    _p("traction_a_min_g", 0.05, "g", 0.0, 2.0, "safety",
       "With pressure_setpoint='traction': acceleration reserve always kept on top of the "
       "current demand. Chosen: covers the set-point rate limits of the trajectory controller."),
    # --- trajectory controller (FLCT, section 3.2) -----------------------------------
    _p("controller", "flct", "-", None, None, "control", "Trajectory controller.", ("flct", "pid")),
    _p("ctrl_rate_hz", 100.0, "Hz", 10.0, 1000.0, "control",
       "Rate of the trajectory and pressure controllers. Chosen: 100 Hz, well above the "
       "sprocket loop bandwidth."),
    _p("Kx", 0.56, "1/s", 0.0, 50.0, "control", "Longitudinal error gain (constant, paper 3.2). Chosen."),
    _p("Ky_min", 174.0, "1/m^2", 0.0, 10000.0, "control", "Lower end of the lateral error gain. Chosen by tuning."),
    _p("Ky_max", 811.0, "1/m^2", 0.0, 10000.0, "control", "Upper end of the lateral error gain. Chosen by tuning."),
    _p("Kpsi_min", 25.8, "1/m", 0.0, 10000.0, "control", "Lower end of the heading error gain. Chosen by tuning."),
    _p("Kpsi_max", 99.0, "1/m", 0.0, 10000.0, "control", "Upper end of the heading error gain. Chosen by tuning."),
    _p("Kp_min", 3.8, "1/s", 0.0, 10000.0, "control", "Lower end of the twist error gain. Chosen by tuning."),
    _p("Kp_max", 14.5, "1/s", 0.0, 10000.0, "control", "Upper end of the twist error gain. Chosen by tuning."),
    _p("Kd_ratio", 0.01, "s", 0.0, 0.1, "control",
       "Kd = Kd_ratio * Kp; the paper advises 0.001-0.1 (3.2.2)."),
    _p("fuzzy_rules", "prose", "-", None, None, "control",
       "Rule base of the gain scheduler: Table 1 'printed', 'transposed' (rows ey), or "
       "'prose' (consistent with the text of 3.2.2). Default chosen by measurement "
       "(docs/reproduction.md).", ("printed", "transposed", "prose")),
    _p("fuzzy_ey_range_m", 0.05, "m", 1e-3, 5.0, "control",
       "|ey| at which the lateral error is fully 'big' (NB/PB). Chosen: the paper's 0.2 m offset."),
    _p("fuzzy_epsi_range_deg", 30.0, "deg", 0.1, 180.0, "control",
       "|e_psi| at which the heading error is fully 'big'. Chosen."),
    _p("sideslip_learning", "auto", "-", None, None, "control",
       "Correct the drivable reference's model s0 from the estimate's vy (companion/trajectory.py): "
       "'auto' only where vy is measured independently of the sideslip model (the truth in SITL; "
       "the EKF's vy comes from that model), 'on', 'off'.", ("auto", "on", "off")),
    _p("twist_Kfb", 0.5, "-", 0.0, 100.0, "control",
       "Proportional twist-error feedback on the track speed targets (beyond the paper, see "
       "companion/trajectory.py). 0 = the paper's FLCT."),
    _p("twist_Ki", 0.39, "1/s", 0.0, 100.0, "control",
       "Integral gain on the twist error, added to the track speed targets (beyond the paper: "
       "its slip inversion ignores lateral sliding in a skid turn). 0 = the paper's FLCT."),
    _p("twist_int_max", 0.05, "m/s", 0.0, 1.0, "control",
       "Limit of the twist integral's contribution to a track speed target."),
    _p("v_max_mps", 0.3, "m/s", 0.01, 5.0, "control",
       "Limit on the desired forward speed of the twist law. Chosen: below the sprocket limit."),
    _p("yaw_rate_max_rps", 1.0, "rad/s", 0.01, 20.0, "control", "Limit on the desired yaw rate. Chosen."),
    _p("s0_reg_rps", 0.05, "rad/s", 1e-4, 10.0, "control",
       "Regularisation of s0 in the controller's model: s0 follows the lateral balance "
       "scaled by tanh(|psi_dot|/s0_reg_rps), so s0 and s0_dot stay bounded as psi_dot -> 0."),
    # --- PID baseline (eq. 41-42) -----------------------------------------------------
    _p("pid_Tp", 5.05, "rad/s per rad", 0.0, 1000.0, "pid", "PID proportional gain Tp (sprocket rad/s per rad). Chosen by tuning."),
    _p("pid_Ti", 123.4, "s", 0.01, 1e4, "pid", "PID integral time Ti. Chosen by tuning."),
    _p("pid_Td", 0.284, "s", 0.0, 100.0, "pid", "PID derivative time Td. Chosen by tuning."),
    _p("pid_k_ey", 13.6, "1/s", 0.0, 100.0, "pid", "Cross-track term k_ey in e_delta = e_psi + atan(k_ey ey / v). Chosen by tuning."),
    _p("pid_k_ex", 46.0, "rad/s per m", 0.0, 1000.0, "pid", "Along-track term k_ex of the sprocket speed. Chosen by tuning."),
    # --- negative-pressure controller (eq. 36-37) -----------------------------------
    _p("fan_Kpf", 2.0, "rpm/Pa", 0.0, 1000.0, "pressure", "Fan PID proportional gain. Chosen by tuning."),
    _p("fan_Kif", 8.0, "rpm/(Pa s)", 0.0, 1e4, "pressure", "Fan PID integral gain. Chosen by tuning."),
    _p("fan_Kdf", 0.0, "rpm s/Pa", 0.0, 100.0, "pressure", "Fan PID derivative gain. Chosen: 0, the gauge is noisy."),
    _p("fan_ff", 1.0, "-", 0.0, 2.0, "pressure",
       "Weight of the feed-forward n_ff = sqrt(p_sp / fan_k_pa_per_rpm2). The paper's Kf p_psi is "
       "linear; a centrifugal fan's pressure grows with n^2, so the feed-forward inverts that."),
    _p("fan_rate_limit_rpm_s", 20000.0, "rpm/s", 1.0, 1e6, "pressure", "Rate limit of the fan speed command. Chosen."),
    _p("setpoint_rate_limit_pa_s", 3000.0, "Pa/s", 1.0, 1e6, "pressure",
       "Rate limit on falling pressure set-points (rises pass at once: safety first). Chosen."),
    # --- fan and suction chamber (not in the paper) ------------------------------------
    _p("fan_max_rpm", 30000.0, "rpm", 100.0, 1e5, "fan", "Fan speed limit. Chosen: a small centrifugal fan."),
    _p("fan_k_pa_per_rpm2", 9.0e-6, "Pa/rpm^2", 1e-9, 1e-3, "fan",
       "Static pressure per squared fan speed at nominal leakage: 8.1 kPa at full speed. Chosen "
       "so the heading-up set-point (about 4.3 kPa) needs about 73% speed."),
    _p("fan_tau_s", 0.15, "s", 0.001, 10.0, "fan", "Fan motor speed lag (first order). Chosen."),
    _p("chamber_tau_s", 0.1, "s", 0.001, 10.0, "fan", "Chamber pressure response (first order). Chosen."),
    _p("leak_amp", 0.15, "-", 0.0, 0.9, "fan",
       "Relative variation of leakage along the wall: static pressure is divided by "
       "1 + leak_amp sin(2 pi X / leak_wavelength_m) sin(2 pi Y / leak_wavelength_m). Chosen."),
    _p("leak_wavelength_m", 1.0, "m", 0.01, 100.0, "fan", "Spatial period of the leakage variation. Chosen."),
    # --- sprocket motors (not in the paper) -------------------------------------------
    _p("motor_tau_s", 0.05, "s", 0.001, 5.0, "motor", "Sprocket speed loop lag (first order). Chosen."),
    _p("motor_omega_max_rps", 15.0, "rad/s", 0.1, 1000.0, "motor",
       "Sprocket speed limit: 0.405 m/s track speed with r = 0.027 m. Chosen."),
    _p("motor_alpha_max_rps2", 40.0, "rad/s^2", 0.1, 1e5, "motor", "Sprocket acceleration limit. Chosen."),
    # --- simulation ---------------------------------------------------------------------
    _p("plant_rate_hz", 1000.0, "Hz", 100.0, 20000.0, "sim", "Plant integration rate."),
    _p("contact_points", 20, "-", 4, 200, "sim", "Contact elements per track in the plant's friction integral."),
    _p("slip_eps_mps", 0.001, "m/s", 1e-6, 0.1, "sim",
       "Velocity regularisation of the plant's Coulomb friction; sets the creep of a parked robot."),
    _p("seed", 1, "-", 0, 2**31 - 1, "sim", "Random seed of a run."),
    _p("log_rate_hz", 50.0, "Hz", 1.0, 1000.0, "sim",
       "Rate of the numeric series in a run's MCAP log (events are logged when they happen). "
       "Chosen: 50 Hz resolves the sprocket loop's 50 ms lag; logging costs time per message."),
    _p("estimator", "ekf", "-", None, None, "sim",
       "What the controllers see: 'ekf' the estimator fed by the sensor models, 'truth' the "
       "plant's true state (for comparison).", ("truth", "ekf")),
    # --- MAVLink vehicle endpoint (companion/mavlink/) ----------------------------------
    _p("mav_sysid", 1, "-", 1, 255, "mavlink", "MAVLink system id of the vehicle (component id is always 1)."),
    _p("mav_autopilot", "ardupilot", "-", None, None, "mavlink",
       "Autopilot identity in HEARTBEAT: 'ardupilot' (MAV_AUTOPILOT_ARDUPILOTMEGA, Rover mode "
       "numbers, C-cast integer parameters, mission item 0 is home) or 'px4' (PX4 main/sub "
       "modes, byte-wise integer parameters, no home item). Both encodings are accepted in "
       "DO_SET_MODE/SET_MODE either way. Chosen 'ardupilot': MAVSDK, MAVProxy and QGC each "
       "start a mission with it (docs/mavlink.md).", ("ardupilot", "px4")),
    _p("mav_local_scale", "spec", "-", None, None, "mavlink",
       "Scaling of x, y of MISSION_ITEM_INT in local frames: 'spec' metres x 1e4 (MAVLink "
       "spec, pymavlink, MAVSDK MissionRaw), 'e7' metres x 1e7 (what MAVProxy and QGC send).",
       ("spec", "e7")),
    _p("tel_attitude_hz", 10.0, "Hz", 0.0, 100.0, "mavlink", "ATTITUDE rate; 0 = off."),
    _p("tel_position_hz", 5.0, "Hz", 0.0, 100.0, "mavlink",
       "LOCAL_POSITION_NED and GLOBAL_POSITION_INT rate; 0 = off."),
    _p("tel_status_hz", 1.0, "Hz", 0.0, 50.0, "mavlink", "SYS_STATUS rate; 0 = off."),
    _p("tel_pressure_hz", 5.0, "Hz", 0.0, 100.0, "mavlink",
       "SCALED_PRESSURE (chamber dp) and NAMED_VALUE_FLOAT DP_SP/DP_MIN/DP_MARGIN rate; 0 = off."),
    _p("tel_outputs_hz", 2.0, "Hz", 0.0, 100.0, "mavlink",
       "NAMED_VALUE_FLOAT TRK_L/TRK_R (sprocket rad/s) and FAN_RPM rate; 0 = off."),
    _p("tel_mission_hz", 1.0, "Hz", 0.0, 50.0, "mavlink", "MISSION_CURRENT rate (also sent on change)."),
    _p("mis_max_items", 500, "-", 1, 65535, "mavlink",
       "Largest mission accepted; a longer MISSION_COUNT is refused with MAV_MISSION_NO_SPACE."),
    _p("mis_timeout_s", 0.5, "s", 0.05, 10.0, "mavlink",
       "Upload: time without the requested item before the request is repeated."),
    _p("mis_retries", 5, "-", 0, 50, "mavlink",
       "Upload: repeats of an unanswered item request before the transfer is cancelled "
       "(the stored mission is kept)."),
    _p("mis_speed_mps", 0.05, "m/s", 0.005, 1.0, "mavlink",
       "Mission speed until a DO_CHANGE_SPEED. Chosen: between the paper's 0.04 and 0.06 m/s."),
    _p("mis_pivot_dps", 20.0, "deg/s", 1.0, 180.0, "mavlink", "Turn rate of the pivots at mission corners."),
    _p("mis_corner_deg", 2.0, "deg", 0.0, 90.0, "mavlink",
       "Heading changes below this at a corner are driven without a pivot."),
    _p("wall_x_min_m", 0.0, "m", -1e4, 1e4, "mavlink", "Wall bounds: left edge (wall X)."),
    _p("wall_x_max_m", 10.0, "m", -1e4, 1e4, "mavlink", "Wall bounds: right edge (wall X)."),
    _p("wall_y_min_m", 0.0, "m", -1e4, 1e4, "mavlink", "Wall bounds: bottom edge (wall Y)."),
    _p("wall_y_max_m", 10.0, "m", -1e4, 1e4, "mavlink", "Wall bounds: top edge (wall Y)."),
    _p("wall_margin_m", 0.2, "m", 0.0, 10.0, "mavlink",
       "Mission positions (and circle extents) must stay this far inside the wall bounds "
       "(about half the robot's size)."),
    _p("origin_lat_deg", 47.397742, "deg", -90.0, 90.0, "mavlink",
       "Latitude that wall point (0, 0) is drawn at on a ground station's map. The wall X axis "
       "maps to east and Y (up) to north. Over MAVLink it travels as float32 (~0.5 m)."),
    _p("origin_lon_deg", 8.545594, "deg", -180.0, 180.0, "mavlink", "Longitude of wall point (0, 0)."),
    # --- failsafes (companion/failsafe.py) ---------------------------------------------
    _p("fs_gcs_timeout_s", 5.0, "s", 0.5, 600.0, "failsafe",
       "Ground-station heartbeat lost for this long while armed (after one was heard): GCS failsafe."),
    _p("fs_gcs_action", "hold", "-", None, None, "failsafe",
       "Action of the GCS failsafe: 'hold' (tracks stopped, suction at its set-point), "
       "'stop' (tracks stopped, full suction), 'none' (report only).", ("hold", "stop", "none")),
    _p("fs_persist_s", 1.5, "s", 0.0, 60.0, "failsafe",
       "A failsafe condition must persist this long before it acts (ArduPilot Rover: 1.5 s)."),
    _p("fs_ekf_action", "stop", "-", None, None, "failsafe",
       "Action when the estimator reports FAILED health.", ("hold", "stop", "none")),
    _p("fs_dp_action", "stop", "-", None, None, "failsafe",
       "Action when the chamber dp stays below dp_min.", ("hold", "stop", "none")),
    _p("fs_dp_persist_s", 0.2, "s", 0.0, 60.0, "failsafe",
       "Persistence of the suction failsafe (shorter: a robot below dp_min may slide)."),
)

# --- sensors (SITL's sensor models) and the estimator ------------------------------------
# Prefixed uwb_, imu_, enc_, baro_ (sensor models, sitl/sensors.py) and ekf_ (the estimator).
# Fault times use -1 for "not scheduled". "LinkTrack" is the Nooploop LinkTrack datasheet /
# NLink protocol, "INS" the SC-INS-100D4 datasheet, "PX4" and "AP" PX4 EKF2 and ArduPilot
# EKF3 defaults.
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
       "Probability of a multipath outlier per sample. docs/clients.md section 3 uses 2%."),
    _p("uwb_outlier_m", 0.5, "m", 0.0, 10.0, "sensors",
       "Outlier magnitude: offset of uwb_outlier_m x U(1, 2) in a random direction. Chosen."),
    _p("uwb_blackout_rate_hz", 0.0, "1/s", 0.0, 10.0, "sensors",
       "Rate of random blackout spells (Poisson). 0 = none; schedule spells explicitly instead."),
    _p("uwb_blackout_mean_s", 2.0, "s", 0.0, 600.0, "sensors", "Mean length of a random blackout spell (exponential)."),
    _p("uwb_blackout_t_s", -1.0, "s", -1.0, 1e6, "sensors", "Start of a scheduled UWB blackout, -1 = none."),
    _p("uwb_blackout_s", 3.0, "s", 0.0, 1e6, "sensors", "Length of the scheduled UWB blackout."),
    _p("uwb_burst_t_s", -1.0, "s", -1.0, 1e6, "sensors",
       "Start of scheduled bursts of outliers (multipath): every sample of a burst is moved by "
       "uwb_burst_m in one direction, drawn per burst. -1 = none."),
    _p("uwb_burst_s", 0.5, "s", 0.0, 1e6, "sensors", "Length of each outlier burst."),
    _p("uwb_burst_m", 0.5, "m", 0.0, 100.0, "sensors", "Offset of the samples in an outlier burst."),
    _p("uwb_burst_n", 1, "-", 1, 10000, "sensors", "Number of outlier bursts."),
    _p("uwb_burst_every_s", 4.0, "s", 0.0, 1e6, "sensors", "Period of the outlier bursts."),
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
       "(docs/clients.md section 3)."),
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
    _p("ekf_vy_sigma_mps", 0.0015, "m/s", 1e-5, 10.0, "estimator",
       "Lateral speed state (Gauss-Markov, on top of the sideslip model): its floor sigma. "
       "The model's residual against sitl/plant.py on the line (psi_dot ~ 0): 0.8-1.4 mm/s."),
    _p("ekf_vy_s0_sigma_m", 0.025, "m", 0.0, 1.0, "estimator",
       "Error of the sideslip model's s0 (centre-of-rotation shift): adds (this x psi_dot)^2 "
       "to the vy state's variance. On the 0.375 m circle (psi_dot 0.2-0.3 rad/s) the "
       "residual is 5-8 mm/s, i.e. 2-3 cm of s0."),
    _p("ekf_vy_tau_s", 4.0, "s", 0.01, 1e4, "estimator",
       "Correlation time of the lateral speed state (the sideslip model's residual against the "
       "plant in closed loop: 0.4-4 s)."),
    _p("ekf_vy_model_gain", 0.88, "-", 0.0, 2.0, "estimator",
       "Gain on the sideslip model vy = s0 psi_dot (estimator/ekf.py SideslipModel, the "
       "friction balance of companion/model.py s0_balance); 0 = no model (vy is the state "
       "alone). 0.88: least squares against sitl/plant.py in closed loop (circle and line)."),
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
    _p("ekf_yaw_sigma_rad", _D(0.3), "rad", 1e-4, 3.2, "estimator",
       "White noise of the IMU yaw assumed by the filter (0.2 deg white in the sensor model, "
       "plus quantisation and margin); its slow error is the yaw bias state."),
    _p("ekf_yaw_bias_sigma_rad", _D(1.5), "rad", 1e-5, 3.2, "estimator",
       "IMU yaw slow error, a Gauss-Markov state (with the white part: the INS's 2 deg). "
       "Fusing the yaw as white 2 deg noise at 100 Hz averaged its slow error away on paper "
       "and let it pull the heading wherever gravity was weighted down (manoeuvres)."),
    _p("ekf_yaw_bias_tau_s", 60.0, "s", 0.1, 1e6, "estimator", "Correlation time of the IMU yaw slow error."),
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
    _p("ekf_acc_dist_gain", 0.65, "-", 0.0, 100.0, "estimator",
       "Heading from gravity: noise added for unmodelled acceleration, gain x the running mean "
       "of (|f| - g cos gamma)^2 (the part along gravity, seen in the magnitude, stands for the "
       "part across it). Measured against sitl/plant.py in closed loop: the across part is "
       "0.12-0.31 of the along part in power and correlated over tens of ms (x 2.3-5 on the "
       "equivalent white noise): 0.6-0.7 on the line and the circle."),
    _p("ekf_acc_dist_tau_s", 0.3, "s", 0.01, 100.0, "estimator",
       "Time constant of that running mean."),
    _p("ekf_acc_gate_chi2", 16.0, "-", 0.1, 1000.0, "estimator", "Gate on the gravity-heading innovation (4 sigma)."),
    _p("ekf_enc_scale", 1.0, "-", 0.5, 1.5, "estimator",
       "Calibration of the encoder speed r(w1+w2)/2 (sprocket radius error). Track slip is "
       "not in it: that is the slip prior (ekf_slip_*) and state."),
    _p("ekf_enc_sigma_mps", 0.003, "m/s", 1e-5, 10.0, "estimator",
       "Encoder speed noise assumed by the filter (quantisation 2 pi r / (cpr dt) / sqrt(6) "
       "~ 0.7 mm/s, plus slip variation)."),
    _p("ekf_enc_slip_frac", 0.05, "-", 0.0, 1.0, "estimator",
       "Relative slip uncertainty added to the encoder noise: sigma^2 += (frac v)^2. Wong's law "
       "gives up to ~7% slip heading up at the set-point pressure."),
    _p("ekf_slip_mean", 0.02, "-", -0.5, 0.5, "estimator",
       "Track slip prior, constant part: the encoders read (1 + i) times the ground speed, "
       "i(psi) = ekf_slip_mean + ekf_slip_sin cos(gamma) sin(psi) + a state (ekf_slip_sigma). "
       "Wong's law: slip grows with the traction the tracks deliver (seal drag and rolling "
       "resistance here, gravity in the sin term)."),
    _p("ekf_slip_sin", 0.06, "-", -0.5, 0.5, "estimator",
       "Track slip prior, the part from gravity along the track (heading up +, down -)."),
    _p("ekf_slip_sigma", 0.04, "-", 1e-5, 1.0, "estimator",
       "Stationary sigma of the slip state (Gauss-Markov): what the prior misses (turning, "
       "accelerating, pressure)."),
    _p("ekf_slip_tau_s", 5.0, "s", 0.01, 1e4, "estimator", "Correlation time of the slip state."),
    _p("ekf_init_pos_sigma_m", 0.1, "m", 1e-4, 100.0, "estimator", "Initial position sigma per axis."),
    _p("ekf_init_psi_sigma_rad", _D(5.0), "rad", 1e-4, 4.0, "estimator", "Initial heading sigma."),
    _p("ekf_init_v_sigma_mps", 0.05, "m/s", 1e-5, 10.0, "estimator", "Initial forward speed sigma."),
    _p("ekf_init_w_sigma_rps", 0.05, "rad/s", 1e-5, 10.0, "estimator", "Initial yaw rate sigma."),
    _p("ekf_init_bias_sigma_rps", 0.01, "rad/s", 1e-6, 1.0, "estimator", "Initial gyro bias sigma."),
    _p("ekf_fail_pos_sigma_m", 0.5, "m", 0.001, 100.0, "estimator", "Position sigma beyond which health is FAILED."),
    _p("ekf_fail_psi_sigma_rad", _D(20.0), "rad", 1e-3, 4.0, "estimator", "Heading sigma beyond which health is FAILED."),
    _p("ekf_nis_tau_s", 1.0, "s", 0.01, 100.0, "estimator",
       "Time constant of the heading consistency monitor (running mean of the gravity heading's "
       "normalised squared innovation, 1 when consistent)."),
    _p("ekf_nis_warn", 6.0, "-", 1.0, 1000.0, "estimator",
       "Health DEGRADED ('heading') while that running mean exceeds this: the heading "
       "references and the gyro disagree (a gyro bias step, a magnetised or bumped IMU)."),
    _p("ekf_gyro_check_s", 2.0, "s", 0.1, 100.0, "estimator",
       "Window of the gyro consistency check (integrated gyro against the heading from gravity)."),
    _p("ekf_gyro_check_avg", 20, "-", 1, 10000, "estimator",
       "Samples averaged at each end of the window."),
    _p("ekf_gyro_check_rad", 0.015, "rad", 1e-4, 3.2, "estimator",
       "Floor on the drift over the window that makes the gyro inconsistent (0.015 rad in "
       "1.8 s: a bias error of 0.008 rad/s)."),
    _p("ekf_gyro_check_sigma", 4.0, "-", 0.5, 100.0, "estimator",
       "Gyro check threshold in sigmas of the drift the filter expects."),
    _p("ekf_gyro_check_corr", 10.0, "-", 1.0, 1000.0, "estimator",
       "Inflation of the averaged gravity-heading noise in the gyro check for its correlation "
       "(tens of ms against 10 ms samples: 2-5; margin for manoeuvres)."),
    _p("ekf_baro_freeze_n", 25, "-", 2, 100000, "estimator",
       "This many identical consecutive dp samples flag the gauge as frozen (noise at the Pa "
       "level makes exact repeats rare)."),
)

CORE_SPECS = SPECS
SPECS = CORE_SPECS + SENSOR_SPECS + ESTIMATOR_SPECS

SPEC_BY_NAME: dict[str, ParamSpec] = {s.name: s for s in SPECS}
assert len(SPEC_BY_NAME) == len(SPECS), "duplicate parameter name"


class Params:
    """An immutable, validated set of parameter values. Read them as attributes.

    >>> p = Params(gamma_deg=30)
    >>> p.gamma_deg, p.m
    (30.0, 2.73)
    """

    __slots__ = tuple(SPEC_BY_NAME) + ("_frozen",)

    def __init__(self, **overrides: Any) -> None:
        values = {s.name: s.default for s in SPECS}
        for name, value in overrides.items():
            values[name] = _spec(name).check(value)
        for name, value in values.items():
            object.__setattr__(self, name, value)
        _check_cross(self)
        object.__setattr__(self, "_frozen", True)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("Params are immutable: use replace()")

    def __delattr__(self, name: str) -> None:
        raise AttributeError("Params are immutable")

    def replace(self, **overrides: Any) -> "Params":
        return Params(**{**self.as_dict(), **overrides})

    def as_dict(self) -> dict[str, float | int | str]:
        return {s.name: getattr(self, s.name) for s in SPECS}

    def changed(self) -> dict[str, float | int | str]:
        """The values that differ from their defaults."""
        return {s.name: getattr(self, s.name) for s in SPECS if getattr(self, s.name) != s.default}

    def __repr__(self) -> str:
        return f"Params({', '.join(f'{k}={v!r}' for k, v in self.changed().items())})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Params) and self.as_dict() == other.as_dict()

    # --- derived quantities used everywhere ---------------------------------------------
    @property
    def G(self) -> float:
        """Weight m g, N."""
        return self.m * self.g

    @property
    def gamma(self) -> float:
        """Wall inclination, rad."""
        return math.radians(self.gamma_deg)

    @property
    def Ap(self) -> float:
        """Chamber area l1 l2, m^2."""
        return self.l1 * self.l2

    @property
    def k_s(self) -> float:
        """Seal ratio Fp / F_delta (geometric unless seal_ratio is set)."""
        if self.seal_ratio > 0.0:
            return self.seal_ratio
        seal_area = (self.l1 + self.l2) * self.d + 4.0 * self.d ** 2 / 3.0
        return math.inf if seal_area == 0.0 else self.Ap / seal_area

    # --- loading ------------------------------------------------------------------------
    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], base: "Params | None" = None) -> "Params":
        """Build from a flat mapping or a TOML-like table of groups ({group: {name: value}})."""
        flat: dict[str, Any] = {}
        for key, value in values.items():
            if isinstance(value, Mapping):
                for name, v in value.items():
                    spec = _spec(name)
                    if spec.group != key:
                        raise ValueError(f"parameter {name!r} belongs to group [{spec.group}], "
                                         f"not [{key}]")
                    flat[name] = v
            else:
                flat[key] = value
        return (base or cls()).replace(**flat)

    @classmethod
    def from_toml(cls, path: str | Path, base: "Params | None" = None) -> "Params":
        data = read_toml(path)
        try:
            return cls.from_mapping(data, base)
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None

    def with_assignments(self, assignments: Iterable[str]) -> "Params":
        """Apply command-line 'name=value' strings."""
        over: dict[str, Any] = {}
        for a in assignments:
            name, sep, value = a.partition("=")
            name = name.strip()
            if not sep or not name:
                raise ValueError(f"--set {a!r}: expected name=value")
            spec = _spec(name)
            value = value.strip()
            # A choice may be given by name or by index (as MAVLink parameters carry it).
            over[name] = int(value) if spec.choices and value.isdigit() else value
        return self.replace(**over)


def read_toml(path: str | Path) -> dict:
    """A TOML file's table; a syntax error is refused naming the file."""
    with open(path, "rb") as f:
        try:
            return tomllib.load(f)
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"{path}: not valid TOML: {e}") from None


def _spec(name: str) -> ParamSpec:
    try:
        return SPEC_BY_NAME[name]
    except KeyError:
        import difflib
        close = difflib.get_close_matches(name, SPEC_BY_NAME, n=3)
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise ValueError(f"unknown parameter {name!r}{hint}") from None


def _check_cross(p: Params) -> None:
    """Constraints between parameters."""
    for lo, hi in (("Ky_min", "Ky_max"), ("Kpsi_min", "Kpsi_max"), ("Kp_min", "Kp_max")):
        if getattr(p, lo) > getattr(p, hi):
            raise ValueError(f"parameter {lo!r} ({getattr(p, lo)}) exceeds {hi!r} ({getattr(p, hi)})")
    if p.mu - p.mu_f - p.mu_delta / p.k_s <= 0.0:
        raise ValueError("parameters 'mu', 'mu_f', 'mu_delta', 'seal_ratio': mu - mu_f - mu_delta/k_s "
                         "must be positive, or no pressure can drive the robot")
    if p.plant_rate_hz < p.ctrl_rate_hz:
        raise ValueError("parameter 'plant_rate_hz' must be at least 'ctrl_rate_hz'")


def describe_table() -> str:
    """The parameter table as Markdown (docs/parameters.md is generated from it)."""
    rows = ["# Parameters", "",
            "Generated from `companion/params.py` by `sitl params > docs/parameters.md`; do not edit.",
            "T2 is Table 2 of Zhang et al., Sensors 2024; 'chosen' defaults are ours, with the reason.",
            "", "| name | group | default | unit | range | description |", "|---|---|---|---|---|---|"]
    for s in SPECS:
        rng = "/".join(s.choices) if s.choices else f"[{s.lo}, {s.hi}]"
        rows.append(f"| `{s.name}` | {s.group} | {s.default} | {s.unit} | {rng} | {s.doc} |")
    return "\n".join(rows)
