"""The robot and its wall: geometry, mass, friction, fan and motors (Table 2 and ours).
Everyone computes with these: the controllers' model, the estimator, the plant."""

from __future__ import annotations

from common.params import Params, param, register


def _check(p: Params) -> None:
    if p.mu - p.mu_f - p.mu_delta / p.k_s <= 0.0:
        raise ValueError("parameters 'mu', 'mu_f', 'mu_delta', 'seal_ratio': mu - mu_f - mu_delta/k_s "
                         "must be positive, or no pressure can drive the robot")


ROBOT_SPECS = register((
    # --- robot geometry and mass (Table 2) -------------------------------------------
    param("m", 2.73, "kg", 0.1, 100.0, "robot", "Robot mass. T2."),
    param("Iz", 0.0383, "kg m^2", 1e-4, 10.0, "robot", "Yaw inertia about the wall normal. T2."),
    param("l", 0.28, "m", 0.02, 2.0, "robot", "Track contact length. T2."),
    param("B", 0.3, "m", 0.02, 2.0, "robot", "Tread: distance between track centre lines. T2.", mav_id="ROB_TREAD"),
    param("H", 0.116, "m", 0.0, 1.0, "robot", "Height of the centre of mass above the wall. T2."),
    param("b", 0.045, "m", 0.005, 0.5, "robot", "Track width. T2 (not used by the model).", mav_id="ROB_TRACK_W"),
    param("l1", 0.193, "m", 0.01, 2.0, "robot", "Suction chamber length. T2."),
    param("l2", 0.179, "m", 0.01, 2.0, "robot", "Suction chamber width. T2."),
    param("d", 0.03, "m", 0.0, 0.5, "robot", "Width of the sealing edge. T2."),
    param("r", 0.027, "m", 0.005, 0.5, "robot", "Sprocket pitch radius. T2."),
    param("n_support", 5, "-", 2, 50, "robot",
       "Support wheels per track, used by the tipping condition of eq. 35. Chosen: the paper "
       "does not give it; 5 is typical of a 0.28 m track (docs/model.md section 5)."),
    param("seal_ratio", 0.0, "-", 0.0, 100.0, "robot",
       "k_s = Fp / F_delta, chamber force over seal-edge force. 0 means geometric: the pressure "
       "falls linearly across the edge, F_delta = dp((l1+l2)d + 4d^2/3), k_s = 2.795 for T2. "
       "Not the safety factor Ks."),
    param("g", 9.81, "m/s^2", 1.0, 30.0, "robot", "Gravitational acceleration."),
    # --- wall and track-wall interaction (Table 2) -----------------------------------
    param("gamma_deg", 0.0, "deg", -90.0, 90.0, "wall",
       "Wall inclination from the vertical: 0 vertical wall, +90 ceiling, -90 floor. The paper "
       "does not give it; its experiments are on a vertical wall."),
    param("mu", 0.57, "-", 0.01, 2.0, "wall", "Track-wall friction coefficient (longitudinal). T2."),
    param("mu_delta", 0.28, "-", 0.0, 2.0, "wall", "Seal-wall friction coefficient (longitudinal). T2."),
    param("mu_f", 0.0263, "-", 0.0, 0.5, "wall", "Rolling resistance coefficient of a track. T2."),
    param("mu_t", 0.388, "-", 0.01, 2.0, "wall", "Track-wall lateral friction coefficient. T2."),
    param("mu_delta_t", 0.224, "-", 0.0, 2.0, "wall", "Seal-wall lateral friction coefficient. T2."),
    param("K_shear", 0.01, "m", 1e-4, 0.5, "wall", "Shear deformation modulus of Wong's track law. T2."),
    param("K_shear_lat", 0.001, "m", 1e-5, 0.5, "wall",
       "Lateral shear deformation modulus (plant only). The paper treats lateral resistance as "
       "Coulomb friction (its F_y and M_r); Wong's theory with K_shear sideways makes a robot "
       "heading sideways on a vertical wall crab about 5 deg under its weight. Chosen: 1 mm, "
       "near-Coulomb (crab about 0.5 deg); set it to K_shear for Wong's isotropic reading."),
    # --- trajectory controller (FLCT, section 3.2) -----------------------------------
    param("v_max_mps", 0.3, "m/s", 0.01, 5.0, "control",
       "Limit on the desired forward speed of the twist law. Chosen: below the sprocket limit."),
    param("s0_reg_rps", 0.05, "rad/s", 1e-4, 10.0, "control",
       "Regularisation of s0 in the controller's model: s0 follows the lateral balance "
       "scaled by tanh(|psi_dot|/s0_reg_rps), so s0 and s0_dot stay bounded as psi_dot -> 0."),
    # --- fan and suction chamber (not in the paper) ------------------------------------
    param("fan_max_rpm", 30000.0, "rpm", 100.0, 1e5, "fan", "Fan speed limit. Chosen: a small centrifugal fan."),
    param("fan_k_pa_per_rpm2", 9.0e-6, "Pa/rpm^2", 1e-9, 1e-3, "fan",
       "Static pressure per squared fan speed at nominal leakage: 8.1 kPa at full speed. Chosen "
       "so the heading-up set-point (about 4.3 kPa) needs about 73% speed.", mav_id="FAN_K_PA"),
    param("fan_tau_s", 0.15, "s", 0.001, 10.0, "fan", "Fan motor speed lag (first order). Chosen."),
    param("chamber_tau_s", 0.1, "s", 0.001, 10.0, "fan", "Chamber pressure response (first order). Chosen."),
    param("leak_amp", 0.15, "-", 0.0, 0.9, "fan",
       "Relative variation of leakage along the wall: static pressure is divided by "
       "1 + leak_amp sin(2 pi X / leak_wavelength_m) sin(2 pi Y / leak_wavelength_m). Chosen."),
    param("leak_wavelength_m", 1.0, "m", 0.01, 100.0, "fan", "Spatial period of the leakage variation. Chosen.", mav_id="FAN_LEAK_WAVELEN"),
    # --- sprocket motors (not in the paper) -------------------------------------------
    param("motor_tau_s", 0.05, "s", 0.001, 5.0, "motor", "Sprocket speed loop lag (first order). Chosen."),
    param("motor_omega_max_rps", 15.0, "rad/s", 0.1, 1000.0, "motor",
       "Sprocket speed limit: 0.405 m/s track speed with r = 0.027 m. Chosen."),
    param("motor_alpha_max_rps2", 40.0, "rad/s^2", 0.1, 1e5, "motor", "Sprocket acceleration limit. Chosen."),
), _check)
