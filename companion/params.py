"""The companion's parameters: controllers, suction, failsafes, the MAVLink vehicle and its
log. The registry and the other packages' tables are in common/params.py; ``Params`` and
the registry's functions are re-exported here for the companion's modules.
"""

from __future__ import annotations

from common.params import (Params, ParamSpec, describe_table, param, read_toml, register, spec,  # noqa: F401
                           specs)


# Why a ground station may not set these (common/params.py, ``config_only``): they describe
# the robot and its safety, and are set only in its own configuration.
_DP_MIN = "the reading of dp_min, the suction floor every set-point is built on"
_FS = "a failsafe's action or persistence: what keeps the robot on the wall when something fails"
_RESTART = "takes effect only at restart"
_GRIP = "the grip boost only raises suction: nothing remote may lower it"


def _check(p: Params) -> None:
    for lo, hi in (("Ky_min", "Ky_max"), ("Kpsi_min", "Kpsi_max"), ("Kp_min", "Kp_max")):
        if getattr(p, lo) > getattr(p, hi):
            raise ValueError(f"parameter {lo!r} ({getattr(p, lo)}) exceeds {hi!r} ({getattr(p, hi)})")


COMPANION_SPECS = register((
    # --- safety analysis (section 2.3, 3.1) ------------------------------------------
    param("Ks", 2.0, "-", 1.0, 10.0, "safety",
       "Pressure safety factor: set-point = Ks dp_min. T2. Over MAVLink only at or above Ks_min, "
       "and only where Ks dp_min stays within what the fan can produce on every heading."),
    param("Ks_min", 1.5, "-", 1.0, 10.0, "safety",
       "Floor of Ks for a ground station. Chosen: the model's errors the margin must cover, a "
       "20% lower mu and the 15% leakage variation (leak_amp), multiply to 1.38.",
       config_only="the floor of the safety factor"),
    param("a_max_g", 0.24, "g", 0.0, 2.0, "safety",
       "Longitudinal acceleration the safe pressure must support, in g. Paper 2.3.",
       config_only=_DP_MIN),
    param("dp_min_form", "summed", "-", None, None, "safety",
       "Traction condition of dp_min: 'summed' is the paper's summed-traction form; 'per_track' "
       "requires the lighter track alone to carry its share (docs/model.md section 5).",
       ("summed", "per_track"), config_only=_DP_MIN, mav_id="SUCT_DPMIN_FORM"),
    param("pressure_setpoint", "paper", "-", None, None, "safety",
       "'paper': Ks dp_min(psi, gamma) with worst-case acceleration at every instant. "
       "'traction': Ks times the pressure that covers the traction the trajectory controller "
       "asks for now (plus a_min_g), never below the static conditions times Ks.",
       ("paper", "traction"), mav_id="SUCT_SETPOINT"),
    param("turn_pressure_floor", "mean", "-", None, None, "safety",
       "Set-point floor while the reference turns (arcs, circles, pivots). 'mean': at least Ks "
       "times the mean of dp_min over all headings, so the chamber does not dip where only the "
       "steering condition binds: there the tracks' lateral friction use reached 0.6 and the "
       "sideslip of a skid turn is least predictable (paper circle: settling 30.7 -> 7.5 s for "
       "6% more fan effort, docs/design.md). 'off': the set-point rule alone (the paper's). Ours.",
       ("mean", "off"), mav_id="SUCT_TURN_FLOOR"),
    param("dp_min_steering", "balance", "-", None, None, "safety",
       "Reading of dp_min's steering condition. 'balance': (G cos(gamma) |cos psi| + mu_t G "
       "sin(gamma)) / ((mu_t + mu_delta_t/k_s) Ap), from the lateral balance the paper writes "
       "before it (eq. 33, F1' + F2' = G cos(gamma) cos(psi) + m a_y). 'printed': eq. 34-35 as "
       "printed, G cos(gamma) |sin psi| / ((mu + mu_delta/k_s) Ap), which vanishes heading "
       "sideways where the lateral load is largest. Ours: 'balance' (docs/reproduction.md, "
       "readings of the paper).", ("balance", "printed"), config_only=_DP_MIN, mav_id="SUCT_DPMIN_STEER"),
    param("dp_min_tipping", "derived", "-", None, None, "safety",
       "Reading of dp_min's lengthwise tipping term. 'derived': 6(n-1)/((n+1) l), from the "
       "support-wheel load of eq. 31 times 2n; 'printed': 2(n-1)/((n+1) l) as eq. 32 and 35 "
       "print it. Ours: 'derived'.", ("derived", "printed"), config_only=_DP_MIN, mav_id="SUCT_DPMIN_TIP"),
    param("grip_boost", "on", "-", None, None, "safety",
       "Raise the suction set-point when the tracks slip more than the estimator's model "
       "explains (companion/grip_boost.py); 'off': the paper's set-point. Ours.", ("on", "off"),
       config_only=_GRIP, mav_id="SUCT_GRIP"),
    param("grip_slip_ref", 0.10, "-", 0.0, 10.0, "safety",
       "Track slip beyond the estimator's prior above which the boost rises. Chosen: above the "
       "0.097 the 21 shipped scenarios reach on the nominal plant.", config_only=_GRIP, mav_id="SUCT_GRIP_SLIP"),
    param("grip_slip_gain", 5.0, "-", 0.0, 100.0, "safety",
       "Boost per unit of slip beyond grip_slip_ref. Chosen: 0.1 of slip beyond it is +0.5.",
       config_only=_GRIP, mav_id="SUCT_GRIP_SLIP_G"),
    param("grip_vy_ref_mps", 0.010, "m/s", 0.0, 1.0, "safety",
       "Lateral speed beyond the skid turn's above which the boost rises. Chosen: above the "
       "nominal plant's 10.6 mm/s peak (start-up turns).", config_only=_GRIP, mav_id="SUCT_GRIP_VY"),
    param("grip_vy_gain", 50.0, "1/(m/s)", 0.0, 1000.0, "safety",
       "Boost per m/s of lateral speed beyond grip_vy_ref_mps. Chosen: 10 mm/s beyond it is +0.5.",
       config_only=_GRIP, mav_id="SUCT_GRIP_VY_G"),
    param("grip_tau_s", 1.0, "s", 0.01, 60.0, "safety",
       "Time constant of the low-pass on both slip signals.", config_only=_GRIP, mav_id="SUCT_GRIP_TAU"),
    param("grip_boost_max", 1.5, "-", 1.0, 10.0, "safety",
       "Largest boost. Chosen: Ks x 1.5 = 3 held every run of the robustness campaign that slid "
       "at Ks = 2 (docs/design.md).", config_only=_GRIP, mav_id="SUCT_GRIP_MAX"),
    param("grip_start_boost", 1.5, "-", 1.0, 10.0, "safety",
       "Boost floor from a new path's start until the robot has converged onto it (the "
       "start-up turn asks the most traction, before the tracks' slip is evidence); 1: none. "
       "Chosen: the cap, grip_boost_max.", config_only=_GRIP, mav_id="SUCT_GRIP_START"),
    param("grip_start_window_m", 0.02, "m", 0.0, 10.0, "safety",
       "Lateral error within which the robot counts as converged onto the path. Chosen inside "
       "adapt_window_m; the one value flown on the campaign (docs/design.md).",
       config_only=_GRIP, mav_id="SUCT_GRIP_WIN"),
    param("grip_start_settle_s", 1.0, "s", 0.0, 600.0, "safety",
       "Time within grip_start_window_m before the start-up floor comes down. Chosen: the one "
       "value flown on the campaign.",
       config_only=_GRIP, mav_id="SUCT_GRIP_SETTLE"),
    param("grip_start_ramp_s", 2.0, "s", 0.0, 600.0, "safety",
       "Time over which the start-up floor comes down to 1 (the set-point's own fall is rate "
       "limited too, setpoint_rate_limit_pa_s).", config_only=_GRIP, mav_id="SUCT_GRIP_RAMP"),
    param("grip_creep_ref_m", 0.015, "m", 0.0, 10.0, "safety",
       "Once converged, lateral error (low-passed over grip_tau_s) beyond which the boost rises: "
       "the robot creeping off the path sideways is grip short of the model's. Chosen: with 3 cm "
       "and 10 per metre 39 of 71 campaign rows passed the tail band, 47 with these (docs/design.md).",
       config_only=_GRIP, mav_id="SUCT_GRIP_CRP"),
    param("grip_creep_gain", 20.0, "1/m", 0.0, 1000.0, "safety",
       "Boost per metre of lateral error beyond grip_creep_ref_m. Chosen: 2.5 cm beyond it is +0.5.",
       config_only=_GRIP, mav_id="SUCT_GRIP_CRP_G"),
    param("traction_margin", 1.25, "-", 1.0, 10.0, "safety",
       "With pressure_setpoint='traction': factor on the pressure the traction asked now needs "
       "(the paper's Ks = 2 stays on the static conditions). Chosen: covers the one-tick lag "
       "of the asked forces and a 20% error in mu.", mav_id="SUCT_TRAC_MARGIN"),
    param("traction_a_min_g", 0.05, "g", 0.0, 2.0, "safety",
       "With pressure_setpoint='traction': acceleration reserve always kept on top of the "
       "current demand. Chosen: covers the set-point rate limits of the trajectory controller.", mav_id="SUCT_TRAC_A_MIN"),
    # --- trajectory controller (FLCT, section 3.2) -----------------------------------
    param("controller", "flct", "-", None, None, "control", "Trajectory controller.", ("flct", "pid")),
    param("ctrl_rate_hz", 100.0, "Hz", 10.0, 1000.0, "control",
       "Rate of the trajectory and pressure controllers. Chosen: 100 Hz, well above the "
       "sprocket loop bandwidth.", config_only=f"the control loop's rate: {_RESTART}"),
    param("Kx", 0.56, "1/s", 0.0, 50.0, "control", "Longitudinal error gain (constant, paper 3.2). Chosen."),
    param("Ky_min", 174.0, "1/m^2", 0.0, 10000.0, "control", "Lower end of the lateral error gain. Chosen by tuning."),
    param("Ky_max", 811.0, "1/m^2", 0.0, 10000.0, "control", "Upper end of the lateral error gain. Chosen by tuning."),
    param("Kpsi_min", 25.8, "1/m", 0.0, 10000.0, "control", "Lower end of the heading error gain. Chosen by tuning."),
    param("Kpsi_max", 99.0, "1/m", 0.0, 10000.0, "control", "Upper end of the heading error gain. Chosen by tuning."),
    param("Kp_min", 3.8, "1/s", 0.0, 10000.0, "control", "Lower end of the twist error gain. Chosen by tuning."),
    param("Kp_max", 14.5, "1/s", 0.0, 10000.0, "control", "Upper end of the twist error gain. Chosen by tuning."),
    param("Kd_ratio", 0.01, "s", 0.0, 0.1, "control",
       "Kd = Kd_ratio * Kp; the paper advises 0.001-0.1 (3.2.2)."),
    param("fuzzy_rules", "prose", "-", None, None, "control",
       "Rule base of the gain scheduler: Table 1 'printed', 'transposed' (rows ey), or "
       "'prose' (consistent with the text of 3.2.2). Default chosen by measurement "
       "(docs/reproduction.md).", ("printed", "transposed", "prose")),
    param("fuzzy_ey_range_m", 0.05, "m", 1e-3, 5.0, "control",
       "|ey| at which the lateral error is fully 'big' (NB/PB). Chosen: the paper gives no "
       "membership functions as numbers (its Fig. 8); 0.05 m, a quarter of its 0.2 m starting "
       "offset, so the scheduler moves over the last part of the approach (measured against "
       "0.2 m in docs/reproduction.md).", mav_id="CTRL_FUZZY_EY"),
    param("fuzzy_epsi_range_deg", 30.0, "deg", 0.1, 180.0, "control",
       "|e_psi| at which the heading error is fully 'big'. Chosen (no number in the paper).", mav_id="CTRL_FUZZY_EPSI"),
    param("reference_heading", "drivable", "-", None, None, "control",
       "Heading the controllers are asked to hold. 'drivable': the path's tangent plus the "
       "sideslip a skid-steered robot has on the wall (on arcs the heading at which its centre "
       "moves along the path, on straights the crab under its weight), companion/drivable.py. "
       "'path': the tangent itself, as the paper's eq. 38-39. Ours.", ("drivable", "path"), mav_id="CTRL_REF_HDG"),
    param("sideslip_learning", "auto", "-", None, None, "control",
       "Correct the drivable reference's model s0 from the estimate's lateral speed vy "
       "(companion/drivable.py): 'auto' only where vy is measured independently of the "
       "sideslip model (estimator='oracle' in SITL: no sensor aboard gives it; the EKF's vy "
       "comes from that model), 'on' whenever vy is known, 'off' (the paper). Ours.",
       ("auto", "on", "off"), mav_id="CTRL_SLIP_LEARN"),
    param("sideslip_adapt", "on", "-", None, None, "control",
       "Scale the drivable reference's model sideslip (turns) and crab (straights) by what the "
       "lateral error says, for a robot or wall off the belief (companion/sideslip_adapt.py); "
       "not where sideslip_learning acts. 'off': the model's sideslip as it is. Ours.",
       ("on", "off"), mav_id="CTRL_SLIP_ADAPT"),
    param("adapt_turn_gain", 5.0, "1/(m s)", 0.0, 20.0, "control",
       "Rate of the turning sideslip's scale per metre of lateral error. Chosen on a 100-run slice "
       "of the robustness campaign: 5 passed 84, 8 83 (docs/design.md).", mav_id="CTRL_AD_TURN_G"),
    param("adapt_turn_ref_deg", 3.0, "deg", 0.01, 45.0, "control",
       "Model sideslip from which the turning scale learns at the full rate (below it, in "
       "proportion).", mav_id="CTRL_AD_TURN_REF"),
    param("adapt_turn_scale_max", 2.0, "-", 1.0, 5.0, "control",
       "Limit of the turning sideslip's scale (and 1 / it below).", mav_id="CTRL_AD_KMAX"),
    param("adapt_crab_gain", 0.4, "rad/(m s)", 0.0, 2.0, "control",
       "Rate of the crab heading per metre of lateral error on a straight. Chosen as "
       "adapt_turn_gain: 0.4 passed 84, 0.25 81.", mav_id="CTRL_AD_CRAB_G"),
    param("adapt_crab_max_deg", 8.0, "deg", 0.0, 30.0, "control",
       "Limit of the adapted crab heading. Chosen: at 15 the slice's heaviest robot on its most "
       "slippery wall crabbed into a slide; at 8 it held.", mav_id="CTRL_AD_CRAB_MAX"),
    param("adapt_window_m", 0.03, "m", 0.0, 1.0, "control",
       "The sideslip adapts only while the robot is within this of the path (a start-up offset "
       "is the feedback's to correct). Chosen: 0.03 passed 84 of the slice, 0.05 80, 0.02 80.",
       mav_id="CTRL_AD_WINDOW"),
    param("twist_feedback", "on", "-", None, None, "control",
       "FLCT's twist-error feedback on the track speed targets (twist_Kfb, twist_Ki): 'on', or "
       "'off' for the paper's FLCT, which sets the speeds from the slip inversion alone. Ours.",
       ("on", "off"), mav_id="CTRL_TWIST_FB"),
    param("twist_Kfb", 0.5, "-", 0.0, 100.0, "control",
       "Proportional twist-error feedback on the track speed targets (beyond the paper, see "
       "companion/trajectory.py). 0 = the paper's FLCT."),
    param("twist_Ki", 0.39, "1/s", 0.0, 100.0, "control",
       "Integral gain on the twist error, added to the track speed targets (beyond the paper: "
       "its slip inversion ignores lateral sliding in a skid turn). 0 = the paper's FLCT."),
    param("twist_int_max", 0.05, "m/s", 0.0, 1.0, "control",
       "Limit of the twist integral's contribution to a track speed target.", mav_id="CTRL_TWIST_IMAX"),
    param("noise_band", "on", "-", None, None, "control",
       "Do not chase the position estimate's noise: within ctrl_noise_sigmas of the path the "
       "lateral error both controllers act on is shrunk (companion/noise_floor.py). 'off': the "
       "paper. No effect on the truth (sigma 0). Ours.", ("on", "off")),
    param("ctrl_noise_heading_deg", 0.5, "deg", 0.0, 10.0, "control",
       "With noise_band on: the heading one sigma of position noise may ask, inside the band. "
       "Chosen: 0.5 passed 25 of a 40-run slice of the robustness campaign, 0.3 21, 0.8 24.", mav_id="CTRL_NOISE_HDG"),
    param("ctrl_noise_sigmas", 3.0, "-", 0.0, 100.0, "control",
       "Width of that noise band in position sigmas; the full lateral gain returns at twice it.", mav_id="CTRL_NOISE_SIGS"),
    param("yaw_rate_max_rps", 1.0, "rad/s", 0.01, 20.0, "control", "Limit on the desired yaw rate. Chosen.", mav_id="CTRL_YAWRATE_MAX"),
    # --- PID baseline (eq. 41-42) -----------------------------------------------------
    param("pid_Tp", 21.8581, "rad/s per rad", 0.0, 1000.0, "pid", "PID proportional gain Tp (sprocket rad/s per rad). Chosen by tuning on the EKF (sitl/tuning.py)."),
    param("pid_Ti", 2.0195, "s", 0.01, 1e4, "pid", "PID integral time Ti. Chosen by tuning on the EKF."),
    param("pid_Td", 0.012, "s", 0.0, 100.0, "pid", "PID derivative time Td. Chosen by tuning on the EKF."),
    param("pid_k_ey", 0.8678, "1/s", 0.0, 100.0, "pid", "Cross-track term k_ey in e_delta = e_psi + atan(k_ey ey / v). Chosen by tuning on the EKF."),
    param("pid_k_ex", 1.0887, "rad/s per m", 0.0, 1000.0, "pid", "Along-track term k_ex of the sprocket speed. Chosen by tuning on the EKF."),
    # --- negative-pressure controller (eq. 36-37) -----------------------------------
    param("fan_Kpf", 2.0, "rpm/Pa", 0.0, 1000.0, "pressure", "Fan PID proportional gain. Chosen by tuning."),
    param("fan_Kif", 8.0, "rpm/(Pa s)", 0.0, 1e4, "pressure", "Fan PID integral gain. Chosen by tuning."),
    param("fan_Kdf", 0.0, "rpm s/Pa", 0.0, 100.0, "pressure", "Fan PID derivative gain. Chosen: 0, the gauge is noisy."),
    param("fan_ff", 1.0, "-", 0.0, 2.0, "pressure",
       "Weight of the feed-forward n_ff = sqrt(p_sp / fan_k_pa_per_rpm2). The paper's Kf p_psi is "
       "linear; a centrifugal fan's pressure grows with n^2, so the feed-forward inverts that."),
    param("fan_rate_limit_rpm_s", 20000.0, "rpm/s", 1.0, 1e6, "pressure", "Rate limit of the fan speed command. Chosen."),
    param("setpoint_rate_limit_pa_s", 3000.0, "Pa/s", 1.0, 1e6, "pressure",
       "Rate limit on falling pressure set-points (rises pass at once: safety first). Chosen.", mav_id="FAN_SP_RATE_LIM"),
    # --- simulation ---------------------------------------------------------------------
    param("log_rate_hz", 50.0, "Hz", 1.0, 1000.0, "sim",
       "Rate of the numeric series in a run's MCAP log (events are logged when they happen). "
       "Chosen: 50 Hz resolves the sprocket loop's 50 ms lag; logging costs time per message."),
    param("log_msg_rate_hz", 10.0, "Hz", 0.1, 100.0, "sim",
       "Rate limit of each kind of per-message log record (/mavlink/commands, /mode, each source "
       "and level of /events; a stored mission at a tenth of it), wall clock; what is dropped is "
       "counted in the log (companion/logchannels.py). Chosen: a command flood was 92 KB/s "
       "(330 MB/h) unlimited; at 10/s a flood adds under 2 KB/s, and no ground station asks "
       "10 commands a second. Read when the log opens."),
    param("log_file_max_mb", 64.0, "MiB", 0.01, 1e6, "sim",
       "The companion's log goes on in a new file once its file holds this much "
       "(companion/logrotate.py). Chosen: about an hour of a mission (20 KB/s at log_rate_hz 50)."),
    param("log_dir_max_mb", 2048.0, "MiB", 0.0, 1e7, "sim",
       "The companion's logs in their directory are kept under this: the oldest are deleted as "
       "a new file starts (0: no bound). Chosen: a day or more of missions on a small SD card."),
    param("log_msg_burst", 50, "-", 1, 10000, "sim",
       "Records of one kind let through at once before the rate limit acts (a mission upload's "
       "burst of events, a few mode changes). Chosen."),
    param("estimator", "ekf", "-", None, None, "sim",
       "What the controllers see: 'ekf' the estimator fed by the sensor models; 'truth' what an "
       "ideal estimator of the sensed states gives (the plant's true pose, speed and yaw rate; "
       "the lateral speed, which no sensor aboard measures, unknown); 'oracle' the plant's "
       "whole state, the lateral speed included (for comparison only).", ("truth", "ekf", "oracle")),
    # --- MAVLink vehicle endpoint (companion/mavlink/) ----------------------------------
    param("mav_sysid", 1, "-", 1, 255, "mavlink", "MAVLink system id of the vehicle (component id is always 1).",
          config_only=f"the vehicle's identity: {_RESTART}"),
    param("mav_autopilot", "ardupilot", "-", None, None, "mavlink",
       "Autopilot identity in HEARTBEAT: 'ardupilot' (MAV_AUTOPILOT_ARDUPILOTMEGA, Rover mode "
       "numbers, C-cast integer parameters, mission item 0 is home) or 'px4' (PX4 main/sub "
       "modes, byte-wise integer parameters, no home item). Both encodings are accepted in "
       "DO_SET_MODE/SET_MODE either way. Chosen 'ardupilot': MAVSDK, MAVProxy and QGC each "
       "start a mission with it (docs/mavlink.md).", ("ardupilot", "px4"),
       config_only=f"the vehicle's identity: {_RESTART}"),
    param("mav_signing", "key", "-", None, None, "mavlink",
       "MAVLink 2 message signing (companion/mavlink/signing.py). 'key': as ArduPilot, required "
       "once a key is provisioned (SETUP_SIGNING or the key file), open while there is none; "
       "'required': also with no key, when nothing but SETUP_SIGNING is accepted.",
       ("key", "required"), config_only="who may talk to the robot"),
    param("mav_gcs_sysid", 0, "-", 0, 255, "mavlink",
       "Ground stations allowed to arm and command: system ids mav_gcs_sysid..mav_gcs_sysid_hi "
       "(ArduPilot's MAV_GCS_SYSID, MAV_GCS_SYSID_HI). 0: any may arm, and the one that armed "
       "commands until disarmed.", config_only="who may command the robot"),
    param("mav_gcs_sysid_hi", 0, "-", 0, 255, "mavlink",
       "Upper end of the allowed ground-station system ids (below mav_gcs_sysid: that one alone).",
       config_only="who may command the robot"),
    param("tel_attitude_hz", 10.0, "Hz", 0.0, 100.0, "mavlink", "ATTITUDE rate; 0 = off."),
    param("tel_position_hz", 5.0, "Hz", 0.0, 100.0, "mavlink",
       "LOCAL_POSITION_NED and GLOBAL_POSITION_INT rate; 0 = off."),
    param("tel_status_hz", 1.0, "Hz", 0.0, 50.0, "mavlink", "SYS_STATUS rate; 0 = off."),
    param("tel_pressure_hz", 5.0, "Hz", 0.0, 100.0, "mavlink",
       "SCALED_PRESSURE (chamber dp) and NAMED_VALUE_FLOAT DP_SP/DP_MIN/DP_MARGIN rate; 0 = off."),
    param("tel_outputs_hz", 2.0, "Hz", 0.0, 100.0, "mavlink",
       "NAMED_VALUE_FLOAT TRK_L/TRK_R (sprocket rad/s) and FAN_RPM rate; 0 = off."),
    param("tel_mission_hz", 1.0, "Hz", 0.0, 50.0, "mavlink", "MISSION_CURRENT rate (also sent on change)."),
    param("mis_max_items", 500, "-", 1, 65535, "mavlink",
       "Largest mission accepted; a longer MISSION_COUNT is refused with MAV_MISSION_NO_SPACE."),
    param("mis_timeout_s", 0.5, "s", 0.05, 10.0, "mavlink",
       "Upload: time without the requested item before the request is repeated."),
    param("mis_retries", 5, "-", 0, 50, "mavlink",
       "Upload: repeats of an unanswered item request before the transfer is cancelled "
       "(the stored mission is kept)."),
    # --- MANUAL driving (companion/manual.py) ------------------------------------------
    param("man_speed_mps", 0.1, "m/s", 0.005, 0.4, "control",
       "MANUAL: forward speed at full stick (MANUAL_CONTROL x = 1000, RC channel 3 at 1900 us). "
       "Chosen: twice the mission speed, a third of v_max_mps; the suction set-point covers "
       "a_max_g at any speed, and the set-point is rate-limited to it. Full turn is mis_pivot_dps.",
       mav_id="CTRL_MAN_SPEED"),
    param("man_timeout_s", 0.2, "s", 0.05, 0.24, "control",
       "MANUAL: a stick input older than this sets the tracks' speed to zero (hardware time). "
       "At most 0.24 s: the sprockets then take about 0.26 s (the command's way to the motors "
       "and five motor_tau_s) to fall below 1 mm/s, so the tracks are stopped within 0.5 s of "
       "the last input (measured, tests/test_guided_manual.py). Chosen: QGC sends its "
       "joysticks every 40 ms; a client must send at least every 0.2 s.", mav_id="CTRL_MAN_TIMEOUT"),
    # --- failsafes (companion/failsafe.py) ---------------------------------------------
    param("fs_gcs_timeout_s", 5.0, "s", 0.5, 600.0, "failsafe",
       "Ground-station heartbeat lost for this long while armed (after one was heard): GCS failsafe."),
    param("fs_gcs_action", "hold", "-", None, None, "failsafe",
       "Action of the GCS failsafe: 'hold' (tracks stopped, suction at its set-point), "
       "'stop' (tracks stopped, full suction), 'none' (report only).", ("hold", "stop", "none"),
       config_only=_FS),
    param("fs_persist_s", 1.5, "s", 0.0, 60.0, "failsafe",
       "A failsafe condition must persist this long before it acts (ArduPilot Rover: 1.5 s).",
       config_only=_FS),
    param("fs_ekf_action", "stop", "-", None, None, "failsafe",
       "Action when the estimator reports FAILED health.", ("hold", "stop", "none"), config_only=_FS),
    param("fs_dp_action", "stop", "-", None, None, "failsafe",
       "Action when the chamber dp stays below dp_min.", ("hold", "stop", "none"), config_only=_FS),
    param("fs_dp_persist_s", 0.2, "s", 0.0, 60.0, "failsafe",
       "Persistence of the suction failsafe (shorter: a robot below dp_min may slide).",
       config_only=_FS),
    param("fs_dev_action", "hold", "-", None, None, "failsafe",
       "Action when a device aboard is silent for fs_dev_silent_s or reports a fault (its "
       "driver's fault, companion/device_health.py): 'hold' (tracks stopped, suction at its "
       "set-point), 'stop' (and full suction) or 'none' (report only); never lowers the fan.",
       ("hold", "stop", "none"), config_only=_FS),
    param("fs_dev_silent_s", 0.5, "s", 0.05, 60.0, "failsafe",
       "A device with no good reading for this long is silent (its health bit clears, the "
       "device failsafe counts it). Chosen: 25 periods of the slowest device aboard (50 Hz); the "
       "estimator's own timeouts (ekf_*_timeout_s) already report the shorter gaps.", config_only=_FS),
    param("fs_fence_action", "hold", "-", None, None, "failsafe",
       "Action when the estimate is beyond the geofence (the wall, or the fence uploaded within "
       "it): 'hold', 'stop' or 'none'; the fan stays on in every case.", ("hold", "stop", "none"),
       config_only=_FS),
    param("fs_fence_persist_s", 0.5, "s", 0.0, 60.0, "failsafe",
       "Persistence of the fence failsafe. Chosen: 0.5 s, 2.5 cm at the mission speed.", config_only=_FS),
    param("fs_fence_margin_m", 0.05, "m", 0.0, 1.0, "failsafe",
       "The estimate may be this far beyond the fence before it counts as a breach (position "
       "noise). Chosen: 5 cm, one sigma of a raw UWB fix (uwb_sigma_m); the estimate is "
       "tighter, and the persistence rides out the rest.", config_only=_FS),
), _check)
