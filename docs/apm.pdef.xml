<?xml version="1.0" encoding="utf-8"?>
<paramfile>
  <vehicles>
    <parameters name="Rover">
      <param humanName="Robot mass" name="Rover:ROB_M" documentation="Robot mass. T2. Parameter file and --set: m. Read-only over MAVLink: describes the robot's body (mass, geometry): dp_min and the suction set-point are computed from it." user="Advanced">
        <field name="Units">kg</field>
        <field name="Range">0.1 100</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Yaw inertia about the wall normal" name="Rover:ROB_IZ" documentation="Yaw inertia about the wall normal. T2. Parameter file and --set: Iz. Read-only over MAVLink: describes the robot's body (mass, geometry): dp_min and the suction set-point are computed from it." user="Advanced">
        <field name="Units">kg m^2</field>
        <field name="Range">0.0001 10</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Track contact length" name="Rover:ROB_L" documentation="Track contact length. T2. Parameter file and --set: l. Read-only over MAVLink: describes the robot's body (mass, geometry): dp_min and the suction set-point are computed from it." user="Advanced">
        <field name="Units">m</field>
        <field name="Range">0.02 2</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Tread: distance between track centre lines" name="Rover:ROB_TREAD" documentation="Tread: distance between track centre lines. T2. Parameter file and --set: B. Read-only over MAVLink: describes the robot's body (mass, geometry): dp_min and the suction set-point are computed from it." user="Advanced">
        <field name="Units">m</field>
        <field name="Range">0.02 2</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Height of the centre of mass above the wall" name="Rover:ROB_H" documentation="Height of the centre of mass above the wall. T2. Parameter file and --set: H. Read-only over MAVLink: describes the robot's body (mass, geometry): dp_min and the suction set-point are computed from it." user="Advanced">
        <field name="Units">m</field>
        <field name="Range">0 1</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Track width" name="Rover:ROB_TRACK_W" documentation="Track width. T2 (not used by the model). Parameter file and --set: b. Read-only over MAVLink: describes the robot's body (mass, geometry): dp_min and the suction set-point are computed from it." user="Advanced">
        <field name="Units">m</field>
        <field name="Range">0.005 0.5</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Suction chamber length" name="Rover:ROB_L1" documentation="Suction chamber length. T2. Parameter file and --set: l1. Read-only over MAVLink: describes the robot's body (mass, geometry): dp_min and the suction set-point are computed from it." user="Advanced">
        <field name="Units">m</field>
        <field name="Range">0.01 2</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Suction chamber width" name="Rover:ROB_L2" documentation="Suction chamber width. T2. Parameter file and --set: l2. Read-only over MAVLink: describes the robot's body (mass, geometry): dp_min and the suction set-point are computed from it." user="Advanced">
        <field name="Units">m</field>
        <field name="Range">0.01 2</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Width of the sealing edge" name="Rover:ROB_D" documentation="Width of the sealing edge. T2. Parameter file and --set: d. Read-only over MAVLink: describes the robot's body (mass, geometry): dp_min and the suction set-point are computed from it." user="Advanced">
        <field name="Units">m</field>
        <field name="Range">0 0.5</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Sprocket pitch radius" name="Rover:ROB_R" documentation="Sprocket pitch radius. T2. Parameter file and --set: r. Read-only over MAVLink: describes the robot's body (mass, geometry): dp_min and the suction set-point are computed from it." user="Advanced">
        <field name="Units">m</field>
        <field name="Range">0.005 0.5</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Support wheels per track, used by the tipping condition of..." name="Rover:ROB_N_SUPPORT" documentation="Support wheels per track, used by the tipping condition of eq. 35. Chosen: the paper does not give it; 5 is typical of a 0.28 m track (docs/model.md section 5). Parameter file and --set: n_support. Read-only over MAVLink: describes the robot's body (mass, geometry): dp_min and the suction set-point are computed from it." user="Advanced">
        <field name="Range">2 50</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="k_s = Fp / F_delta, chamber force over seal-edge force" name="Rover:ROB_SEAL_RATIO" documentation="k_s = Fp / F_delta, chamber force over seal-edge force. 0 means geometric: the pressure falls linearly across the edge, F_delta = dp((l1+l2)d + 4d^2/3), k_s = 2.795 for T2. Not the safety factor Ks. Parameter file and --set: seal_ratio. Read-only over MAVLink: describes the robot's body (mass, geometry): dp_min and the suction set-point are computed from it." user="Advanced">
        <field name="Range">0 100</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Gravitational acceleration" name="Rover:ROB_G" documentation="Gravitational acceleration. Parameter file and --set: g. Read-only over MAVLink: describes the robot's body (mass, geometry): dp_min and the suction set-point are computed from it." user="Advanced">
        <field name="Units">m/s^2</field>
        <field name="Range">1 30</field>
        <field name="ReadOnly">True</field>
      </param>
    </parameters>
  </vehicles>
  <libraries>
    <parameters name="WALL_">
      <param humanName="Wall inclination from the vertical: 0 vertical wall, +90..." name="WALL_GAMMA" documentation="Wall inclination from the vertical: 0 vertical wall, +90 ceiling, -90 floor. The paper does not give it; its experiments are on a vertical wall. Parameter file and --set: gamma_deg. Read-only over MAVLink: describes the wall (inclination, friction): dp_min is computed from it." user="Advanced">
        <field name="Units">deg</field>
        <field name="Range">-90 90</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Track-wall friction coefficient (longitudinal)" name="WALL_MU" documentation="Track-wall friction coefficient (longitudinal). T2. Parameter file and --set: mu. Read-only over MAVLink: describes the wall (inclination, friction): dp_min is computed from it." user="Advanced">
        <field name="Range">0.01 2</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Seal-wall friction coefficient (longitudinal)" name="WALL_MU_DELTA" documentation="Seal-wall friction coefficient (longitudinal). T2. Parameter file and --set: mu_delta. Read-only over MAVLink: describes the wall (inclination, friction): dp_min is computed from it." user="Advanced">
        <field name="Range">0 2</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Rolling resistance coefficient of a track" name="WALL_MU_F" documentation="Rolling resistance coefficient of a track. T2. Parameter file and --set: mu_f. Read-only over MAVLink: describes the wall (inclination, friction): dp_min is computed from it." user="Advanced">
        <field name="Range">0 0.5</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Track-wall lateral friction coefficient" name="WALL_MU_T" documentation="Track-wall lateral friction coefficient. T2. Parameter file and --set: mu_t. Read-only over MAVLink: describes the wall (inclination, friction): dp_min is computed from it." user="Advanced">
        <field name="Range">0.01 2</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Seal-wall lateral friction coefficient" name="WALL_MU_DELTA_T" documentation="Seal-wall lateral friction coefficient. T2. Parameter file and --set: mu_delta_t. Read-only over MAVLink: describes the wall (inclination, friction): dp_min is computed from it." user="Advanced">
        <field name="Range">0 2</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Shear deformation modulus of Wong's track law" name="WALL_K_SHEAR" documentation="Shear deformation modulus of Wong's track law. T2. Parameter file and --set: K_shear. Read-only over MAVLink: describes the wall (inclination, friction): dp_min is computed from it." user="Advanced">
        <field name="Units">m</field>
        <field name="Range">0.0001 0.5</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Lateral shear deformation modulus (plant only)" name="WALL_K_SHEAR_LAT" documentation="Lateral shear deformation modulus (plant only). The paper treats lateral resistance as Coulomb friction (its F_y and M_r); Wong's theory with K_shear sideways makes a robot heading sideways on a vertical wall crab about 5 deg under its weight. Chosen: 1 mm, near-Coulomb (crab about 0.5 deg); set it to K_shear for Wong's isotropic reading. Parameter file and --set: K_shear_lat. Read-only over MAVLink: describes the wall (inclination, friction): dp_min is computed from it." user="Advanced">
        <field name="Units">m</field>
        <field name="Range">1e-05 0.5</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Wall bounds: left edge (wall X)" name="WALL_X_MIN" documentation="Wall bounds: left edge (wall X). Parameter file and --set: wall_x_min_m." user="Standard">
        <field name="Units">m</field>
        <field name="Range">-10000 10000</field>
      </param>
      <param humanName="Wall bounds: right edge (wall X)" name="WALL_X_MAX" documentation="Wall bounds: right edge (wall X). Parameter file and --set: wall_x_max_m." user="Standard">
        <field name="Units">m</field>
        <field name="Range">-10000 10000</field>
      </param>
      <param humanName="Wall bounds: bottom edge (wall Y)" name="WALL_Y_MIN" documentation="Wall bounds: bottom edge (wall Y). Parameter file and --set: wall_y_min_m." user="Standard">
        <field name="Units">m</field>
        <field name="Range">-10000 10000</field>
      </param>
      <param humanName="Wall bounds: top edge (wall Y)" name="WALL_Y_MAX" documentation="Wall bounds: top edge (wall Y). Parameter file and --set: wall_y_max_m." user="Standard">
        <field name="Units">m</field>
        <field name="Range">-10000 10000</field>
      </param>
      <param humanName="Mission positions (and circle extents) must stay this far..." name="WALL_MARGIN" documentation="Mission positions (and circle extents) must stay this far inside the wall bounds (about half the robot's size). Parameter file and --set: wall_margin_m." user="Standard">
        <field name="Units">m</field>
        <field name="Range">0 10</field>
      </param>
    </parameters>
    <parameters name="CTRL_">
      <param humanName="Limit on the desired forward speed of the twist law" name="CTRL_V_MAX" documentation="Limit on the desired forward speed of the twist law. Chosen: below the sprocket limit. Parameter file and --set: v_max_mps." user="Standard">
        <field name="Units">m/s</field>
        <field name="Range">0.01 5</field>
      </param>
      <param humanName="Regularisation of s0 in the controller's model: s0 follows..." name="CTRL_S0_REG" documentation="Regularisation of s0 in the controller's model: s0 follows the lateral balance scaled by tanh(|psi_dot|/s0_reg_rps), so s0 and s0_dot stay bounded as psi_dot -&gt; 0. Parameter file and --set: s0_reg_rps." user="Standard">
        <field name="Units">rad/s</field>
        <field name="Range">0.0001 10</field>
      </param>
      <param humanName="Trajectory controller" name="CTRL_CONTROLLER" documentation="Trajectory controller. Parameter file and --set: controller." user="Standard">
        <values>
          <value code="0">flct</value>
          <value code="1">pid</value>
        </values>
      </param>
      <param humanName="Rate of the trajectory and pressure controllers" name="CTRL_RATE" documentation="Rate of the trajectory and pressure controllers. Chosen: 100 Hz, well above the sprocket loop bandwidth. Parameter file and --set: ctrl_rate_hz. Read-only over MAVLink: the control loop's rate: takes effect only at restart." user="Advanced">
        <field name="Units">Hz</field>
        <field name="Range">10 1000</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Longitudinal error gain (constant, paper 3.2)" name="CTRL_KX" documentation="Longitudinal error gain (constant, paper 3.2). Chosen. Parameter file and --set: Kx." user="Standard">
        <field name="Units">1/s</field>
        <field name="Range">0 50</field>
      </param>
      <param humanName="Lower end of the lateral error gain" name="CTRL_KY_MIN" documentation="Lower end of the lateral error gain. Chosen by tuning. Parameter file and --set: Ky_min." user="Standard">
        <field name="Units">1/m^2</field>
        <field name="Range">0 10000</field>
      </param>
      <param humanName="Upper end of the lateral error gain" name="CTRL_KY_MAX" documentation="Upper end of the lateral error gain. Chosen by tuning. Parameter file and --set: Ky_max." user="Standard">
        <field name="Units">1/m^2</field>
        <field name="Range">0 10000</field>
      </param>
      <param humanName="Lower end of the heading error gain" name="CTRL_KPSI_MIN" documentation="Lower end of the heading error gain. Chosen by tuning. Parameter file and --set: Kpsi_min." user="Standard">
        <field name="Units">1/m</field>
        <field name="Range">0 10000</field>
      </param>
      <param humanName="Upper end of the heading error gain" name="CTRL_KPSI_MAX" documentation="Upper end of the heading error gain. Chosen by tuning. Parameter file and --set: Kpsi_max." user="Standard">
        <field name="Units">1/m</field>
        <field name="Range">0 10000</field>
      </param>
      <param humanName="Lower end of the twist error gain" name="CTRL_KP_MIN" documentation="Lower end of the twist error gain. Chosen by tuning. Parameter file and --set: Kp_min." user="Standard">
        <field name="Units">1/s</field>
        <field name="Range">0 10000</field>
      </param>
      <param humanName="Upper end of the twist error gain" name="CTRL_KP_MAX" documentation="Upper end of the twist error gain. Chosen by tuning. Parameter file and --set: Kp_max." user="Standard">
        <field name="Units">1/s</field>
        <field name="Range">0 10000</field>
      </param>
      <param humanName="Kd = Kd_ratio * Kp; the paper advises 0.001-0.1 (3.2.2)" name="CTRL_KD_RATIO" documentation="Kd = Kd_ratio * Kp; the paper advises 0.001-0.1 (3.2.2). Parameter file and --set: Kd_ratio." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0 0.1</field>
      </param>
      <param humanName="Rule base of the gain scheduler: Table 1 'printed',..." name="CTRL_FUZZY_RULES" documentation="Rule base of the gain scheduler: Table 1 'printed', 'transposed' (rows ey), or 'prose' (consistent with the text of 3.2.2). Default chosen by measurement (docs/reproduction.md). Parameter file and --set: fuzzy_rules." user="Standard">
        <values>
          <value code="0">printed</value>
          <value code="1">transposed</value>
          <value code="2">prose</value>
        </values>
      </param>
      <param humanName="|ey| at which the lateral error is fully 'big' (NB/PB)" name="CTRL_FUZZY_EY" documentation="|ey| at which the lateral error is fully 'big' (NB/PB). Chosen: the paper gives no membership functions as numbers (its Fig. 8); 0.05 m, a quarter of its 0.2 m starting offset, so the scheduler moves over the last part of the approach (measured against 0.2 m in docs/reproduction.md). Parameter file and --set: fuzzy_ey_range_m." user="Standard">
        <field name="Units">m</field>
        <field name="Range">0.001 5</field>
      </param>
      <param humanName="|e_psi| at which the heading error is fully 'big'" name="CTRL_FUZZY_EPSI" documentation="|e_psi| at which the heading error is fully 'big'. Chosen (no number in the paper). Parameter file and --set: fuzzy_epsi_range_deg." user="Standard">
        <field name="Units">deg</field>
        <field name="Range">0.1 180</field>
      </param>
      <param humanName="Heading the controllers are asked to hold" name="CTRL_REF_HDG" documentation="Heading the controllers are asked to hold. 'drivable': the path's tangent plus the sideslip a skid-steered robot has on the wall (on arcs the heading at which its centre moves along the path, on straights the crab under its weight), companion/drivable.py. 'path': the tangent itself, as the paper's eq. 38-39. Ours. Parameter file and --set: reference_heading." user="Standard">
        <values>
          <value code="0">drivable</value>
          <value code="1">path</value>
        </values>
      </param>
      <param humanName="Correct the drivable reference's model s0 from the..." name="CTRL_SLIP_LEARN" documentation="Correct the drivable reference's model s0 from the estimate's lateral speed vy (companion/drivable.py): 'auto' only where vy is measured independently of the sideslip model (estimator='oracle' in SITL: no sensor aboard gives it; the EKF's vy comes from that model), 'on' whenever vy is known, 'off' (the paper). Ours. Parameter file and --set: sideslip_learning." user="Standard">
        <values>
          <value code="0">auto</value>
          <value code="1">on</value>
          <value code="2">off</value>
        </values>
      </param>
      <param humanName="Scale the drivable reference's model sideslip (turns) and..." name="CTRL_SLIP_ADAPT" documentation="Scale the drivable reference's model sideslip (turns) and crab (straights) by what the lateral error says, for a robot or wall off the belief (companion/sideslip_adapt.py); not where sideslip_learning acts. 'off': the model's sideslip as it is. Ours. Parameter file and --set: sideslip_adapt." user="Standard">
        <values>
          <value code="0">on</value>
          <value code="1">off</value>
        </values>
      </param>
      <param humanName="Rate of the turning sideslip's scale per metre of lateral..." name="CTRL_AD_TURN_G" documentation="Rate of the turning sideslip's scale per metre of lateral error. Chosen on a 100-run slice of the robustness campaign: 5 passed 84, 8 83 (docs/design.md). Parameter file and --set: adapt_turn_gain." user="Standard">
        <field name="Units">1/(m s)</field>
        <field name="Range">0 20</field>
      </param>
      <param humanName="Model sideslip from which the turning scale learns at the..." name="CTRL_AD_TURN_REF" documentation="Model sideslip from which the turning scale learns at the full rate (below it, in proportion). Parameter file and --set: adapt_turn_ref_deg." user="Standard">
        <field name="Units">deg</field>
        <field name="Range">0.01 45</field>
      </param>
      <param humanName="Limit of the turning sideslip's scale (and 1 / it below)" name="CTRL_AD_KMAX" documentation="Limit of the turning sideslip's scale (and 1 / it below). Parameter file and --set: adapt_turn_scale_max." user="Standard">
        <field name="Range">1 5</field>
      </param>
      <param humanName="Rate of the crab heading per metre of lateral error on a..." name="CTRL_AD_CRAB_G" documentation="Rate of the crab heading per metre of lateral error on a straight. Chosen as adapt_turn_gain: 0.4 passed 84, 0.25 81. Parameter file and --set: adapt_crab_gain." user="Standard">
        <field name="Units">rad/(m s)</field>
        <field name="Range">0 2</field>
      </param>
      <param humanName="Limit of the adapted crab heading" name="CTRL_AD_CRAB_MAX" documentation="Limit of the adapted crab heading. Chosen: at 15 the slice's heaviest robot on its most slippery wall crabbed into a slide; at 8 it held. Parameter file and --set: adapt_crab_max_deg." user="Standard">
        <field name="Units">deg</field>
        <field name="Range">0 30</field>
      </param>
      <param humanName="The sideslip adapts only while the robot is within this of..." name="CTRL_AD_WINDOW" documentation="The sideslip adapts only while the robot is within this of the path (a start-up offset is the feedback's to correct). Chosen: 0.03 passed 84 of the slice, 0.05 80, 0.02 80. Parameter file and --set: adapt_window_m." user="Standard">
        <field name="Units">m</field>
        <field name="Range">0 1</field>
      </param>
      <param humanName="FLCT's twist-error feedback on the track speed targets..." name="CTRL_TWIST_FB" documentation="FLCT's twist-error feedback on the track speed targets (twist_Kfb, twist_Ki): 'on', or 'off' for the paper's FLCT, which sets the speeds from the slip inversion alone. Ours. Parameter file and --set: twist_feedback." user="Standard">
        <values>
          <value code="0">on</value>
          <value code="1">off</value>
        </values>
      </param>
      <param humanName="Proportional twist-error feedback on the track speed..." name="CTRL_TWIST_KFB" documentation="Proportional twist-error feedback on the track speed targets (beyond the paper, see companion/trajectory.py). 0 = the paper's FLCT. Parameter file and --set: twist_Kfb." user="Standard">
        <field name="Range">0 100</field>
      </param>
      <param humanName="Integral gain on the twist error, added to the track speed..." name="CTRL_TWIST_KI" documentation="Integral gain on the twist error, added to the track speed targets (beyond the paper: its slip inversion ignores lateral sliding in a skid turn). 0 = the paper's FLCT. Parameter file and --set: twist_Ki." user="Standard">
        <field name="Units">1/s</field>
        <field name="Range">0 100</field>
      </param>
      <param humanName="Limit of the twist integral's contribution to a track speed..." name="CTRL_TWIST_IMAX" documentation="Limit of the twist integral's contribution to a track speed target. Parameter file and --set: twist_int_max." user="Standard">
        <field name="Units">m/s</field>
        <field name="Range">0 1</field>
      </param>
      <param humanName="Do not chase the position estimate's noise: within..." name="CTRL_NOISE_BAND" documentation="Do not chase the position estimate's noise: within ctrl_noise_sigmas of the path the lateral error both controllers act on is shrunk (companion/noise_floor.py). 'off': the paper. No effect on the truth (sigma 0). Ours. Parameter file and --set: noise_band." user="Standard">
        <values>
          <value code="0">on</value>
          <value code="1">off</value>
        </values>
      </param>
      <param humanName="With noise_band on: the heading one sigma of position noise..." name="CTRL_NOISE_HDG" documentation="With noise_band on: the heading one sigma of position noise may ask, inside the band. Chosen: 0.5 passed 25 of a 40-run slice of the robustness campaign, 0.3 21, 0.8 24. Parameter file and --set: ctrl_noise_heading_deg." user="Standard">
        <field name="Units">deg</field>
        <field name="Range">0 10</field>
      </param>
      <param humanName="Width of that noise band in position sigmas; the full..." name="CTRL_NOISE_SIGS" documentation="Width of that noise band in position sigmas; the full lateral gain returns at twice it. Parameter file and --set: ctrl_noise_sigmas." user="Standard">
        <field name="Range">0 100</field>
      </param>
      <param humanName="Limit on the desired yaw rate" name="CTRL_YAWRATE_MAX" documentation="Limit on the desired yaw rate. Chosen. Parameter file and --set: yaw_rate_max_rps." user="Standard">
        <field name="Units">rad/s</field>
        <field name="Range">0.01 20</field>
      </param>
      <param humanName="MANUAL: forward speed at full stick (MANUAL_CONTROL x =..." name="CTRL_MAN_SPEED" documentation="MANUAL: forward speed at full stick (MANUAL_CONTROL x = 1000, RC channel 3 at 1900 us). Chosen: twice the mission speed, a third of v_max_mps; the suction set-point covers a_max_g at any speed, and the set-point is rate-limited to it. Full turn is mis_pivot_dps. Parameter file and --set: man_speed_mps." user="Standard">
        <field name="Units">m/s</field>
        <field name="Range">0.005 0.4</field>
      </param>
      <param humanName="MANUAL: a stick input older than this sets the tracks'..." name="CTRL_MAN_TIMEOUT" documentation="MANUAL: a stick input older than this sets the tracks' speed to zero (hardware time). At most 0.24 s: the sprockets then take about 0.26 s (the command's way to the motors and five motor_tau_s) to fall below 1 mm/s, so the tracks are stopped within 0.5 s of the last input (measured, tests/test_guided_manual.py). Chosen: QGC sends its joysticks every 40 ms; a client must send at least every 0.2 s. Parameter file and --set: man_timeout_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.05 0.24</field>
      </param>
    </parameters>
    <parameters name="FAN_">
      <param humanName="Fan speed limit" name="FAN_MAX" documentation="Fan speed limit. Chosen: a small centrifugal fan. Parameter file and --set: fan_max_rpm. Read-only over MAVLink: the fan's physical limits and model: the suction failsafe and the suction check use them." user="Advanced">
        <field name="Units">rpm</field>
        <field name="Range">100 100000</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Static pressure per squared fan speed at nominal leakage:..." name="FAN_K_PA" documentation="Static pressure per squared fan speed at nominal leakage: 8.1 kPa at full speed. Chosen so the heading-up set-point (about 4.3 kPa) needs about 73% speed. Parameter file and --set: fan_k_pa_per_rpm2. Read-only over MAVLink: the fan's physical limits and model: the suction failsafe and the suction check use them." user="Advanced">
        <field name="Units">Pa/rpm^2</field>
        <field name="Range">1e-09 0.001</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Fan motor speed lag (first order)" name="FAN_TAU" documentation="Fan motor speed lag (first order). Chosen. Parameter file and --set: fan_tau_s. Read-only over MAVLink: the fan's physical limits and model: the suction failsafe and the suction check use them." user="Advanced">
        <field name="Units">s</field>
        <field name="Range">0.001 10</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Chamber pressure response (first order)" name="FAN_CHAMBER_TAU" documentation="Chamber pressure response (first order). Chosen. Parameter file and --set: chamber_tau_s. Read-only over MAVLink: the fan's physical limits and model: the suction failsafe and the suction check use them." user="Advanced">
        <field name="Units">s</field>
        <field name="Range">0.001 10</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Relative variation of leakage along the wall: static..." name="FAN_LEAK_AMP" documentation="Relative variation of leakage along the wall: static pressure is divided by 1 + leak_amp sin(2 pi X / leak_wavelength_m) sin(2 pi Y / leak_wavelength_m). Chosen. Parameter file and --set: leak_amp. Read-only over MAVLink: the fan's physical limits and model: the suction failsafe and the suction check use them." user="Advanced">
        <field name="Range">0 0.9</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Spatial period of the leakage variation" name="FAN_LEAK_WAVELEN" documentation="Spatial period of the leakage variation. Chosen. Parameter file and --set: leak_wavelength_m. Read-only over MAVLink: the fan's physical limits and model: the suction failsafe and the suction check use them." user="Advanced">
        <field name="Units">m</field>
        <field name="Range">0.01 100</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Fan PID proportional gain" name="FAN_KPF" documentation="Fan PID proportional gain. Chosen by tuning. Parameter file and --set: fan_Kpf. Read-only over MAVLink: the pressure loop's tuning, what holds the robot on the wall: a feed-forward weight of 0 or the largest P gain let the chamber fall 0.9-1.6 kPa below dp_min (tests/test_param_safety.py)." user="Advanced">
        <field name="Units">rpm/Pa</field>
        <field name="Range">0 1000</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Fan PID integral gain" name="FAN_KIF" documentation="Fan PID integral gain. Chosen by tuning. Parameter file and --set: fan_Kif. Read-only over MAVLink: the pressure loop's tuning, what holds the robot on the wall: a feed-forward weight of 0 or the largest P gain let the chamber fall 0.9-1.6 kPa below dp_min (tests/test_param_safety.py)." user="Advanced">
        <field name="Units">rpm/(Pa s)</field>
        <field name="Range">0 10000</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Fan PID derivative gain" name="FAN_KDF" documentation="Fan PID derivative gain. Chosen: 0, the gauge is noisy. Parameter file and --set: fan_Kdf. Read-only over MAVLink: the pressure loop's tuning, what holds the robot on the wall: a feed-forward weight of 0 or the largest P gain let the chamber fall 0.9-1.6 kPa below dp_min (tests/test_param_safety.py)." user="Advanced">
        <field name="Units">rpm s/Pa</field>
        <field name="Range">0 100</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Weight of the feed-forward n_ff = sqrt(p_sp /..." name="FAN_FF" documentation="Weight of the feed-forward n_ff = sqrt(p_sp / fan_k_pa_per_rpm2). The paper's Kf p_psi is linear; a centrifugal fan's pressure grows with n^2, so the feed-forward inverts that. Parameter file and --set: fan_ff. Read-only over MAVLink: the pressure loop's tuning, what holds the robot on the wall: a feed-forward weight of 0 or the largest P gain let the chamber fall 0.9-1.6 kPa below dp_min (tests/test_param_safety.py)." user="Advanced">
        <field name="Range">0 2</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Rate limit of the fan speed command" name="FAN_RATE_LIMIT" documentation="Rate limit of the fan speed command. Chosen. Parameter file and --set: fan_rate_limit_rpm_s. Read-only over MAVLink: the pressure loop's tuning, what holds the robot on the wall: a feed-forward weight of 0 or the largest P gain let the chamber fall 0.9-1.6 kPa below dp_min (tests/test_param_safety.py)." user="Advanced">
        <field name="Units">rpm/s</field>
        <field name="Range">1 1000000</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Rate limit on falling pressure set-points (rises pass at..." name="FAN_SP_RATE_LIM" documentation="Rate limit on falling pressure set-points (rises pass at once: safety first). Chosen. Parameter file and --set: setpoint_rate_limit_pa_s. Read-only over MAVLink: the pressure loop's tuning, what holds the robot on the wall: a feed-forward weight of 0 or the largest P gain let the chamber fall 0.9-1.6 kPa below dp_min (tests/test_param_safety.py)." user="Advanced">
        <field name="Units">Pa/s</field>
        <field name="Range">1 1000000</field>
        <field name="ReadOnly">True</field>
      </param>
    </parameters>
    <parameters name="MOT_">
      <param humanName="Sprocket speed loop lag (first order)" name="MOT_TAU" documentation="Sprocket speed loop lag (first order). Chosen. Parameter file and --set: motor_tau_s. Read-only over MAVLink: the sprocket motors' physical limits." user="Advanced">
        <field name="Units">s</field>
        <field name="Range">0.001 5</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Sprocket speed limit: 0.405 m/s track speed with r = 0.027 m" name="MOT_OMEGA_MAX" documentation="Sprocket speed limit: 0.405 m/s track speed with r = 0.027 m. Chosen. Parameter file and --set: motor_omega_max_rps. Read-only over MAVLink: the sprocket motors' physical limits." user="Advanced">
        <field name="Units">rad/s</field>
        <field name="Range">0.1 1000</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Sprocket acceleration limit" name="MOT_ALPHA_MAX" documentation="Sprocket acceleration limit. Chosen. Parameter file and --set: motor_alpha_max_rps2. Read-only over MAVLink: the sprocket motors' physical limits." user="Advanced">
        <field name="Units">rad/s^2</field>
        <field name="Range">0.1 100000</field>
        <field name="ReadOnly">True</field>
      </param>
    </parameters>
    <parameters name="EKF_">
      <param humanName="Fusion horizon lag: measurements are buffered and fused in..." name="EKF_DELAY" documentation="Fusion horizon lag: measurements are buffered and fused in time-stamp order at t - ekf_delay_s, then an output predictor carries the state to t (PX4 EKF2 / AP EKF3 design). Must cover the largest sensor delay (UWB 100 ms). 0 fuses on arrival. Parameter file and --set: ekf_delay_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0 1</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="A measurement older than the horizon is fused at the..." name="EKF_LATE_MAX" documentation="A measurement older than the horizon is fused at the horizon (counted as 'late'); older than the horizon by more than this it is dropped. Parameter file and --set: ekf_late_max_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0 10</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Longest single prediction step" name="EKF_MAX_DT" documentation="Longest single prediction step. Parameter file and --set: ekf_max_dt_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.001 1</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Measurement buffer size; the oldest are dropped beyond it" name="EKF_BUFFER_LEN" documentation="Measurement buffer size; the oldest are dropped beyond it. Parameter file and --set: ekf_buffer_len." user="Standard">
        <field name="Range">10 100000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Process noise: white forward acceleration driving v" name="EKF_Q_ACCEL" documentation="Process noise: white forward acceleration driving v. Chosen (covers 0.24 g braking only slowly; the encoders carry fast speed changes). Parameter file and --set: ekf_q_accel_mps2." user="Standard">
        <field name="Units">m/s^2/sqrt(Hz)</field>
        <field name="Range">0 100</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Process noise: white yaw acceleration driving psi_dot" name="EKF_Q_YAW_ACC" documentation="Process noise: white yaw acceleration driving psi_dot. Chosen. Parameter file and --set: ekf_q_yaw_acc_rps2." user="Standard">
        <field name="Units">rad/s^2/sqrt(Hz)</field>
        <field name="Range">0 100</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Heading random walk" name="EKF_Q_PSI" documentation="Heading random walk. Stands for the slowly varying errors of the heading references that the filter does not carry as states (accelerometer bias: 2 mg is 0.12 deg; vibration; the IMU yaw's slow error), so P does not shrink below them: it keeps the heading sigma near 0.17 deg on a vertical wall. Chosen by the NEES test at the full sensor models (pose NEES mean 3.1-3.8 over 8 runs; 0.015 gave 4.0-5.1). Parameter file and --set: ekf_q_psi_rad_rts." user="Standard">
        <field name="Units">rad/sqrt(s)</field>
        <field name="Range">0 10</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Lateral speed state (Gauss-Markov, on top of the sideslip..." name="EKF_VY_SIGMA" documentation="Lateral speed state (Gauss-Markov, on top of the sideslip model): its floor sigma. The model's residual against sitl/plant.py on the line (psi_dot ~ 0): 0.8-1.4 mm/s. Parameter file and --set: ekf_vy_sigma_mps." user="Standard">
        <field name="Units">m/s</field>
        <field name="Range">1e-05 10</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Error of the sideslip model's s0 (centre-of-rotation..." name="EKF_VY_S0_SIGMA" documentation="Error of the sideslip model's s0 (centre-of-rotation shift): adds (this x psi_dot)^2 to the vy state's variance. On the 0.375 m circle (psi_dot 0.2-0.3 rad/s) the residual is 5-8 mm/s, i.e. 2-3 cm of s0. Parameter file and --set: ekf_vy_s0_sigma_m." user="Standard">
        <field name="Units">m</field>
        <field name="Range">0 1</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Correlation time of the lateral speed state (the sideslip..." name="EKF_VY_TAU" documentation="Correlation time of the lateral speed state (the sideslip model's residual against the plant in closed loop: 0.4-4 s). Parameter file and --set: ekf_vy_tau_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.01 10000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Gain on the sideslip model vy = s0 psi_dot..." name="EKF_VY_MDL_GAIN" documentation="Gain on the sideslip model vy = s0 psi_dot (estimator/ekf.py SideslipModel, the friction balance of companion/model.py s0_balance); 0 = no model (vy is the state alone). 0.88: least squares against sitl/plant.py in closed loop (circle and line). Parameter file and --set: ekf_vy_model_gain." user="Standard">
        <field name="Range">0 2</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Process noise on X, Y: what the model still leaves out (tag..." name="EKF_Q_POS" documentation="Process noise on X, Y: what the model still leaves out (tag vibration, wall unevenness). Chosen. Parameter file and --set: ekf_q_pos_mps." user="Standard">
        <field name="Units">m/s/sqrt(Hz)</field>
        <field name="Range">0 10</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Gyro bias random walk (matches imu_gyro_brw_rps_rts)" name="EKF_Q_GYRO_BIAS" documentation="Gyro bias random walk (matches imu_gyro_brw_rps_rts). Parameter file and --set: ekf_q_gyro_bias_rps_rts." user="Standard">
        <field name="Units">rad/s/sqrt(s)</field>
        <field name="Range">0 1</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="UWB noise per axis assumed by the filter; the device's..." name="EKF_UWB_SIGMA" documentation="UWB noise per axis assumed by the filter; the device's sigma_m is used if larger. Parameter file and --set: ekf_uwb_sigma_m." user="Standard">
        <field name="Units">m</field>
        <field name="Range">0.001 10</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Floor on the UWB noise (AP floors Nooploop at 0.1 m; ours..." name="EKF_UWB_SIG_MIN" documentation="Floor on the UWB noise (AP floors Nooploop at 0.1 m; ours is lower because the test bench reports 5 cm). Parameter file and --set: ekf_uwb_sigma_floor_m." user="Standard">
        <field name="Units">m</field>
        <field name="Range">0 10</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Mahalanobis gate on the 2-D UWB innovation: chi-square(2)..." name="EKF_UWB_GATE" documentation="Mahalanobis gate on the 2-D UWB innovation: chi-square(2) at 99.73% ('3 sigma'). PX4 and AP gate position at 5 sigma (chi2 = 25 per axis). Parameter file and --set: ekf_uwb_gate_chi2." user="Standard">
        <field name="Range">0.1 1000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Every UWB sample rejected for this long (while samples keep..." name="EKF_UWB_RESET" documentation="Every UWB sample rejected for this long (while samples keep arriving): reset position to the UWB and inflate P, like PX4's reset on innovation-check timeout. Parameter file and --set: ekf_uwb_reset_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.1 10000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="1: fuse the tag's velocity when it reports one" name="EKF_UWB_USE_VEL" documentation="1: fuse the tag's velocity when it reports one. Parameter file and --set: ekf_uwb_use_vel." user="Standard">
        <field name="Range">0 1</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="UWB velocity noise per axis assumed by the filter" name="EKF_UWB_VEL_SIG" documentation="UWB velocity noise per axis assumed by the filter. Parameter file and --set: ekf_uwb_vel_sigma_mps." user="Standard">
        <field name="Units">m/s</field>
        <field name="Range">0.001 10</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="No UWB fused for this long: health DEGRADED ('not aiding..." name="EKF_UWB_TIMEOUT" documentation="No UWB fused for this long: health DEGRADED ('not aiding after about 1 s', PX4/AP). Parameter file and --set: ekf_uwb_timeout_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.05 100</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="No IMU sample for this long: DEGRADED" name="EKF_IMU_TIMEOUT" documentation="No IMU sample for this long: DEGRADED. Parameter file and --set: ekf_imu_timeout_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.01 100</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="No encoder sample for this long: DEGRADED" name="EKF_ENC_TIMEOUT" documentation="No encoder sample for this long: DEGRADED. Parameter file and --set: ekf_enc_timeout_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.01 100</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="White noise of the IMU yaw assumed by the filter (0.2 deg..." name="EKF_YAW_SIGMA" documentation="White noise of the IMU yaw assumed by the filter (0.2 deg white in the sensor model, plus quantisation and margin); its slow error is the yaw bias state. Parameter file and --set: ekf_yaw_sigma_rad." user="Standard">
        <field name="Units">rad</field>
        <field name="Range">0.0001 3.2</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="IMU yaw slow error, a Gauss-Markov state (with the white..." name="EKF_YAW_BIAS_SIG" documentation="IMU yaw slow error, a Gauss-Markov state (with the white part: the INS's 2 deg). Fusing the yaw as white 2 deg noise at 100 Hz averaged its slow error away on paper and let it pull the heading wherever gravity was weighted down (manoeuvres). Parameter file and --set: ekf_yaw_bias_sigma_rad." user="Standard">
        <field name="Units">rad</field>
        <field name="Range">1e-05 3.2</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Correlation time of the IMU yaw slow error" name="EKF_YAW_BIAS_TAU" documentation="Correlation time of the IMU yaw slow error. Parameter file and --set: ekf_yaw_bias_tau_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.1 1000000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Gate on the yaw innovation (chi-square 1 dof, 4 sigma)" name="EKF_YAW_GATE" documentation="Gate on the yaw innovation (chi-square 1 dof, 4 sigma). Parameter file and --set: ekf_yaw_gate_chi2." user="Standard">
        <field name="Range">0.1 1000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Gyro noise per sample assumed by the filter" name="EKF_GYRO_SIGMA" documentation="Gyro noise per sample assumed by the filter. Parameter file and --set: ekf_gyro_sigma_rps." user="Standard">
        <field name="Units">rad/s</field>
        <field name="Range">1e-06 10</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Noise of the in-plane specific force assumed by the..." name="EKF_ACC_SIGMA" documentation="Noise of the in-plane specific force assumed by the heading-from-gravity update (sensor noise plus unmodelled acceleration); heading noise = this / (g cos gamma). Parameter file and --set: ekf_acc_sigma_mps2." user="Standard">
        <field name="Units">m/s^2</field>
        <field name="Range">0.0001 10</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Heading from gravity is skipped when |cos gamma| is below..." name="EKF_ACC_MIN_COS" documentation="Heading from gravity is skipped when |cos gamma| is below this (the in-plane gravity g cos gamma is too small to define a direction: near-horizontal surfaces, |gamma| &gt; 75.5 deg). Parameter file and --set: ekf_acc_min_cos." user="Standard">
        <field name="Range">0 1</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Heading from gravity is skipped when the in-plane specific..." name="EKF_ACC_MAG_TOL" documentation="Heading from gravity is skipped when the in-plane specific force (centripetal part removed) differs from g cos gamma by more than this fraction (bumps, hard braking). Parameter file and --set: ekf_acc_mag_tol." user="Standard">
        <field name="Range">0 10</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Heading from gravity: noise added for unmodelled..." name="EKF_ACC_DIST_GN" documentation="Heading from gravity: noise added for unmodelled acceleration, gain x the running mean of (|f| - g cos gamma)^2 (the part along gravity, seen in the magnitude, stands for the part across it). Measured against sitl/plant.py in closed loop: the across part is 0.12-0.31 of the along part in power and correlated over tens of ms (x 2.3-5 on the equivalent white noise): 0.6-0.7 on the line and the circle. Parameter file and --set: ekf_acc_dist_gain." user="Standard">
        <field name="Range">0 100</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Time constant of that running mean" name="EKF_ACC_DIST_TAU" documentation="Time constant of that running mean. Parameter file and --set: ekf_acc_dist_tau_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.01 100</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Gate on the gravity-heading innovation (4 sigma)" name="EKF_ACC_GATE" documentation="Gate on the gravity-heading innovation (4 sigma). Parameter file and --set: ekf_acc_gate_chi2." user="Standard">
        <field name="Range">0.1 1000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Calibration of the encoder speed r(w1+w2)/2 (sprocket..." name="EKF_ENC_SCALE" documentation="Calibration of the encoder speed r(w1+w2)/2 (sprocket radius error). Track slip is not in it: that is the slip prior (ekf_slip_*) and state. Parameter file and --set: ekf_enc_scale." user="Standard">
        <field name="Range">0.5 1.5</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Encoder speed noise assumed by the filter (quantisation 2..." name="EKF_ENC_SIGMA" documentation="Encoder speed noise assumed by the filter (quantisation 2 pi r / (cpr dt) / sqrt(6) ~ 0.7 mm/s, plus slip variation). Parameter file and --set: ekf_enc_sigma_mps." user="Standard">
        <field name="Units">m/s</field>
        <field name="Range">1e-05 10</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Relative slip uncertainty added to the encoder noise:..." name="EKF_ENC_SLIP_FR" documentation="Relative slip uncertainty added to the encoder noise: sigma^2 += (frac v)^2. Wong's law gives up to ~7% slip heading up at the set-point pressure. Parameter file and --set: ekf_enc_slip_frac." user="Standard">
        <field name="Range">0 1</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Track slip prior, constant part: the encoders read (1 + i)..." name="EKF_SLIP_MEAN" documentation="Track slip prior, constant part: the encoders read (1 + i) times the ground speed, i(psi) = ekf_slip_mean + ekf_slip_sin cos(gamma) sin(psi) + a state (ekf_slip_sigma). Wong's law: slip grows with the traction the tracks deliver (seal drag and rolling resistance here, gravity in the sin term). Parameter file and --set: ekf_slip_mean." user="Standard">
        <field name="Range">-0.5 0.5</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Track slip prior, the part from gravity along the track..." name="EKF_SLIP_SIN" documentation="Track slip prior, the part from gravity along the track (heading up +, down -). Parameter file and --set: ekf_slip_sin." user="Standard">
        <field name="Range">-0.5 0.5</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Stationary sigma of the slip state (Gauss-Markov): what the..." name="EKF_SLIP_SIGMA" documentation="Stationary sigma of the slip state (Gauss-Markov): what the prior misses (turning, accelerating, pressure). Parameter file and --set: ekf_slip_sigma." user="Standard">
        <field name="Range">1e-05 1</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Correlation time of the slip state" name="EKF_SLIP_TAU" documentation="Correlation time of the slip state. Parameter file and --set: ekf_slip_tau_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.01 10000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Initial position sigma per axis" name="EKF_INIT_POS" documentation="Initial position sigma per axis. Parameter file and --set: ekf_init_pos_sigma_m." user="Standard">
        <field name="Units">m</field>
        <field name="Range">0.0001 100</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Initial heading sigma" name="EKF_INIT_PSI" documentation="Initial heading sigma. Parameter file and --set: ekf_init_psi_sigma_rad." user="Standard">
        <field name="Units">rad</field>
        <field name="Range">0.0001 4</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Initial forward speed sigma" name="EKF_INIT_V" documentation="Initial forward speed sigma. Parameter file and --set: ekf_init_v_sigma_mps." user="Standard">
        <field name="Units">m/s</field>
        <field name="Range">1e-05 10</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Initial yaw rate sigma" name="EKF_INIT_W" documentation="Initial yaw rate sigma. Parameter file and --set: ekf_init_w_sigma_rps." user="Standard">
        <field name="Units">rad/s</field>
        <field name="Range">1e-05 10</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Initial gyro bias sigma" name="EKF_INIT_BIAS" documentation="Initial gyro bias sigma. Parameter file and --set: ekf_init_bias_sigma_rps." user="Standard">
        <field name="Units">rad/s</field>
        <field name="Range">1e-06 1</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Position sigma beyond which health is FAILED" name="EKF_FAIL_POS" documentation="Position sigma beyond which health is FAILED. Parameter file and --set: ekf_fail_pos_sigma_m." user="Standard">
        <field name="Units">m</field>
        <field name="Range">0.001 100</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Heading sigma beyond which health is FAILED" name="EKF_FAIL_PSI" documentation="Heading sigma beyond which health is FAILED. Parameter file and --set: ekf_fail_psi_sigma_rad." user="Standard">
        <field name="Units">rad</field>
        <field name="Range">0.001 4</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Time constant of the heading consistency monitor (running..." name="EKF_NIS_TAU" documentation="Time constant of the heading consistency monitor (running mean of the gravity heading's normalised squared innovation, 1 when consistent). Parameter file and --set: ekf_nis_tau_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.01 100</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Health DEGRADED ('heading') while that running mean exceeds..." name="EKF_NIS_WARN" documentation="Health DEGRADED ('heading') while that running mean exceeds this: the heading references and the gyro disagree (a gyro bias step, a magnetised or bumped IMU). Parameter file and --set: ekf_nis_warn." user="Standard">
        <field name="Range">1 1000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Window of the gyro consistency check (integrated gyro..." name="EKF_GYR_CHK_S" documentation="Window of the gyro consistency check (integrated gyro against the heading from gravity). Parameter file and --set: ekf_gyro_check_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.1 100</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Samples averaged at each end of the window" name="EKF_GYR_CHK_AVG" documentation="Samples averaged at each end of the window. Parameter file and --set: ekf_gyro_check_avg." user="Standard">
        <field name="Range">1 10000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Floor on the drift over the window that makes the gyro..." name="EKF_GYR_CHK_RAD" documentation="Floor on the drift over the window that makes the gyro inconsistent (0.015 rad in 1.8 s: a bias error of 0.008 rad/s). Parameter file and --set: ekf_gyro_check_rad." user="Standard">
        <field name="Units">rad</field>
        <field name="Range">0.0001 3.2</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Gyro check threshold in sigmas of the drift the filter..." name="EKF_GYR_CHK_SIG" documentation="Gyro check threshold in sigmas of the drift the filter expects. Parameter file and --set: ekf_gyro_check_sigma." user="Standard">
        <field name="Range">0.5 100</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Inflation of the averaged gravity-heading noise in the gyro..." name="EKF_GYR_CHK_CORR" documentation="Inflation of the averaged gravity-heading noise in the gyro check for its correlation (tens of ms against 10 ms samples: 2-5; margin for manoeuvres). Parameter file and --set: ekf_gyro_check_corr." user="Standard">
        <field name="Range">1 1000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Gyro plainly wrong (health FAILED 'gyro', the gyro out of..." name="EKF_GYR_FAIL_RPS" documentation="Gyro plainly wrong (health FAILED 'gyro', the gyro out of the filter): the heading it integrates parts from the heading from gravity faster than this over ekf_gyro_fail_s. Chosen: 100x the turn-on bias sigma (0.005 rad/s), twice the fastest turn of the shipped scenarios (0.25 rad/s on the paper circle); smaller steps are the slow check's (DEGRADED, bias re-learned). Parameter file and --set: ekf_gyro_fail_rps." user="Standard">
        <field name="Units">rad/s</field>
        <field name="Range">0.01 100</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Sliding window of that check" name="EKF_GYR_FAIL_S" documentation="Sliding window of that check. Chosen: a 10 rad/s step crosses the threshold within 3-4 samples; the gravity heading's noise over it stays a fraction of the 0.1 rad floor. Parameter file and --set: ekf_gyro_fail_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.02 10</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="That threshold is also at least this many sigmas of the two..." name="EKF_GYR_FAIL_SIG" documentation="That threshold is also at least this many sigmas of the two gravity headings it compares (their noise grows with the unmodelled acceleration in manoeuvres). Chosen: 'plainly' wrong, far beyond the gate's 4 sigma. Parameter file and --set: ekf_gyro_fail_sigma." user="Standard">
        <field name="Range">1 1000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Consecutive gravity samples beyond the threshold before the..." name="EKF_GYR_FAIL_N" documentation="Consecutive gravity samples beyond the threshold before the gyro has failed (one bumped accelerometer sample is not a gyro fault). 30 ms at 100 Hz. Parameter file and --set: ekf_gyro_fail_n." user="Standard">
        <field name="Range">1 1000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="The output predictor skips a gyro sample further than this..." name="EKF_GYR_OUT_GATE" documentation="The output predictor skips a gyro sample further than this from the filter's yaw rate (a gyro failing, before the gross check has its ekf_gyro_fail_n samples). Chosen: 2.5x the largest such difference of the shipped scenarios on the plant (0.59 rad/s; 99.9% under 0.51), so it never acts on a sound gyro. Parameter file and --set: ekf_gyro_out_gate_rps." user="Standard">
        <field name="Units">rad/s</field>
        <field name="Range">0.01 100</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="The gyro is taken back once it has agreed with gravity this..." name="EKF_GYR_FAIL_CLR" documentation="The gyro is taken back once it has agreed with gravity this long (a transient). Chosen. Parameter file and --set: ekf_gyro_fail_clear_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0 1000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Window of the UWB-against-encoders check: the displacement..." name="EKF_ODO_CHK_S" documentation="Window of the UWB-against-encoders check: the displacement of the fused UWB fixes against the encoders' dead reckoning (health FAILED 'position'). Chosen: long enough for the averaged fixes' noise (3 cm) to be small against a robot's 0.2 m at 0.055 m/s. Parameter file and --set: ekf_odo_check_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.5 1000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Fused UWB fixes averaged at each end of that window (0.1 s..." name="EKF_ODO_CHK_AVG" documentation="Fused UWB fixes averaged at each end of that window (0.1 s at the tag's 50 Hz). Parameter file and --set: ekf_odo_check_avg." user="Standard">
        <field name="Range">1 1000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Floor of the disagreement over the window that makes UWB..." name="EKF_ODO_FAIL_M" documentation="Floor of the disagreement over the window that makes UWB and the encoders inconsistent (a stuck encoder at 0.055 m/s: 0.22 m in 4 s; outlier bursts are rejected fixes and do not count). Chosen. Parameter file and --set: ekf_odo_fail_m." user="Standard">
        <field name="Units">m</field>
        <field name="Range">0.001 100</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Plus this fraction of the dead-reckoned distance: the track..." name="EKF_ODO_FAIL_FR" documentation="Plus this fraction of the dead-reckoned distance: the track slip the prior and state miss (measured on the plant: the PID weaving up the wall drives its tracks 40% faster than the ground, 0.6 of the threshold at 0.25; all shipped scenarios under 0.5 of it). Parameter file and --set: ekf_odo_fail_frac." user="Standard">
        <field name="Range">0 10</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="The threshold is also at least this many sigmas of the..." name="EKF_ODO_FAIL_SIG" documentation="The threshold is also at least this many sigmas of the averaged fixes' noise (with ekf_uwb_sigma_m: 3 cm, below the floor). Parameter file and --set: ekf_odo_fail_sigma." user="Standard">
        <field name="Range">1 1000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="This many position resets to UWB (each after..." name="EKF_UWB_FAIL_RST" documentation="This many position resets to UWB (each after ekf_uwb_reset_s of nothing but rejected fixes) within ekf_uwb_fail_window_s: UWB and the dead reckoning keep parting, FAILED 'position'. One reset is a multipath spell; two in a row are not noise. Parameter file and --set: ekf_uwb_fail_resets." user="Standard">
        <field name="Range">1 1000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="Window of that count" name="EKF_UWB_FAIL_WIN" documentation="Window of that count. Parameter file and --set: ekf_uwb_fail_window_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">1 10000</field>
        <field name="RebootRequired">True</field>
      </param>
      <param humanName="This many identical consecutive dp samples flag the gauge..." name="EKF_BARO_FRZ_N" documentation="This many identical consecutive dp samples flag the gauge as frozen (noise at the Pa level makes exact repeats rare). Parameter file and --set: ekf_baro_freeze_n." user="Standard">
        <field name="Range">2 100000</field>
        <field name="RebootRequired">True</field>
      </param>
    </parameters>
    <parameters name="MAV_">
      <param humanName="Scaling of x, y of MISSION_ITEM_INT in local frames: 'spec'..." name="MAV_LOCAL_SCALE" documentation="Scaling of x, y of MISSION_ITEM_INT in local frames: 'spec' metres x 1e4 (MAVLink spec, pymavlink, MAVSDK MissionRaw), 'e7' metres x 1e7 (what MAVProxy and QGC send). Parameter file and --set: mav_local_scale." user="Standard">
        <values>
          <value code="0">spec</value>
          <value code="1">e7</value>
        </values>
      </param>
      <param humanName="Latitude that wall point (0, 0) is drawn at on a ground..." name="MAV_ORIGIN_LAT" documentation="Latitude that wall point (0, 0) is drawn at on a ground station's map. The wall X axis maps to east and Y (up) to north. Over MAVLink it travels as float32 (~0.5 m). Parameter file and --set: origin_lat_deg." user="Standard">
        <field name="Units">deg</field>
        <field name="Range">-90 90</field>
      </param>
      <param humanName="Longitude of wall point (0, 0)" name="MAV_ORIGIN_LON" documentation="Longitude of wall point (0, 0). Parameter file and --set: origin_lon_deg." user="Standard">
        <field name="Units">deg</field>
        <field name="Range">-180 180</field>
      </param>
      <param humanName="MAVLink system id of the vehicle (component id is always 1)" name="MAV_SYSID" documentation="MAVLink system id of the vehicle (component id is always 1). Parameter file and --set: mav_sysid. Read-only over MAVLink: the vehicle's identity: takes effect only at restart." user="Advanced">
        <field name="Range">1 255</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Autopilot identity in HEARTBEAT: 'ardupilot'..." name="MAV_AUTOPILOT" documentation="Autopilot identity in HEARTBEAT: 'ardupilot' (MAV_AUTOPILOT_ARDUPILOTMEGA, Rover mode numbers, C-cast integer parameters, mission item 0 is home) or 'px4' (PX4 main/sub modes, byte-wise integer parameters, no home item). Both encodings are accepted in DO_SET_MODE/SET_MODE either way. Chosen 'ardupilot': MAVSDK, MAVProxy and QGC each start a mission with it (docs/mavlink.md). Parameter file and --set: mav_autopilot. Read-only over MAVLink: the vehicle's identity: takes effect only at restart." user="Advanced">
        <field name="ReadOnly">True</field>
        <values>
          <value code="0">ardupilot</value>
          <value code="1">px4</value>
        </values>
      </param>
      <param humanName="MAVLink 2 message signing (companion/mavlink/signing.py)" name="MAV_SIGNING" documentation="MAVLink 2 message signing (companion/mavlink/signing.py). 'key': as ArduPilot, required once a key is provisioned (SETUP_SIGNING or the key file), open while there is none; 'required': also with no key, when nothing but SETUP_SIGNING is accepted. Parameter file and --set: mav_signing. Read-only over MAVLink: who may talk to the robot." user="Advanced">
        <field name="ReadOnly">True</field>
        <values>
          <value code="0">key</value>
          <value code="1">required</value>
        </values>
      </param>
      <param humanName="Ground stations allowed to arm and command: system ids..." name="MAV_GCS_SYSID" documentation="Ground stations allowed to arm and command: system ids mav_gcs_sysid..mav_gcs_sysid_hi (ArduPilot's MAV_GCS_SYSID, MAV_GCS_SYSID_HI). 0: any may arm, and the one that armed commands until disarmed. Parameter file and --set: mav_gcs_sysid. Read-only over MAVLink: who may command the robot." user="Advanced">
        <field name="Range">0 255</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Upper end of the allowed ground-station system ids (below..." name="MAV_GCS_SYSID_HI" documentation="Upper end of the allowed ground-station system ids (below mav_gcs_sysid: that one alone). Parameter file and --set: mav_gcs_sysid_hi. Read-only over MAVLink: who may command the robot." user="Advanced">
        <field name="Range">0 255</field>
        <field name="ReadOnly">True</field>
      </param>
    </parameters>
    <parameters name="MIS_">
      <param humanName="Mission speed until a DO_CHANGE_SPEED" name="MIS_SPEED" documentation="Mission speed until a DO_CHANGE_SPEED. Chosen: between the paper's 0.04 and 0.06 m/s. Parameter file and --set: mis_speed_mps." user="Standard">
        <field name="Units">m/s</field>
        <field name="Range">0.005 1</field>
      </param>
      <param humanName="Turn rate of the pivots at mission corners" name="MIS_PIVOT" documentation="Turn rate of the pivots at mission corners. Parameter file and --set: mis_pivot_dps." user="Standard">
        <field name="Units">deg/s</field>
        <field name="Range">1 180</field>
      </param>
      <param humanName="Heading changes below this at a corner are driven without a..." name="MIS_CORNER" documentation="Heading changes below this at a corner are driven without a pivot. Parameter file and --set: mis_corner_deg." user="Standard">
        <field name="Units">deg</field>
        <field name="Range">0 90</field>
      </param>
      <param humanName="A waypoint closer than this to where its leg starts counts..." name="MIS_ACCEPT_RAD" documentation="A waypoint closer than this to where its leg starts counts as reached: no leg and no pivot onto a bearing the position noise sets. Chosen: the 1 cm tracking band; at a mission's start the estimate is 3-5 mm off the truth, and paper_straight.plan's first waypoint, 2.9 mm from its start, pivoted the robot 0-112 deg by chance before. Parameter file and --set: mis_accept_radius_m." user="Standard">
        <field name="Units">m</field>
        <field name="Range">0.001 1</field>
      </param>
      <param humanName="Longest mission accepted: its reference, driven from its..." name="MIS_MAX_DURATION" documentation="Longest mission accepted: its reference, driven from its first item, must end within this. Chosen: 10 h, longer than any mission on a 10 m wall at the lowest speed; 1e30 s loiters were accepted and flown before. Parameter file and --set: mis_max_duration_s. Read-only over MAVLink: a mission sanity limit: the link's missions are checked against it." user="Advanced">
        <field name="Units">s</field>
        <field name="Range">60 604800</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Most turns of one NAV_LOITER_TURNS" name="MIS_MAX_TURNS" documentation="Most turns of one NAV_LOITER_TURNS. Chosen: 100 turns of a 0.5 m circle take 1.7 h at the default speed; 1e9 turns were accepted and flown before. Parameter file and --set: mis_max_turns. Read-only over MAVLink: a mission sanity limit: the link's missions are checked against it." user="Advanced">
        <field name="Range">1 10000</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Longest time of one hold, NAV_LOITER_TIME, NAV_DELAY or..." name="MIS_MAX_DELAY" documentation="Longest time of one hold, NAV_LOITER_TIME, NAV_DELAY or CONDITION_DELAY. Chosen: 1 h. Parameter file and --set: mis_max_delay_s. Read-only over MAVLink: a mission sanity limit: the link's missions are checked against it." user="Advanced">
        <field name="Units">s</field>
        <field name="Range">1 86400</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Slowest DO_CHANGE_SPEED accepted (the fastest is v_max_mps)" name="MIS_SPEED_MIN" documentation="Slowest DO_CHANGE_SPEED accepted (the fastest is v_max_mps). Chosen: the lower bound of mis_speed_mps; a 1e-30 m/s speed was accepted before and never ended. Parameter file and --set: mis_speed_min_mps. Read-only over MAVLink: a mission sanity limit: the link's missions are checked against it." user="Advanced">
        <field name="Units">m/s</field>
        <field name="Range">0.001 0.1</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Largest mission accepted; a longer MISSION_COUNT is refused..." name="MIS_MAX_ITEMS" documentation="Largest mission accepted; a longer MISSION_COUNT is refused with MAV_MISSION_NO_SPACE. Parameter file and --set: mis_max_items." user="Standard">
        <field name="Range">1 65535</field>
      </param>
      <param humanName="Upload: time without the requested item before the request..." name="MIS_TIMEOUT" documentation="Upload: time without the requested item before the request is repeated. Parameter file and --set: mis_timeout_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.05 10</field>
      </param>
      <param humanName="Upload: repeats of an unanswered item request before the..." name="MIS_RETRIES" documentation="Upload: repeats of an unanswered item request before the transfer is cancelled (the stored mission is kept). Parameter file and --set: mis_retries." user="Standard">
        <field name="Range">0 50</field>
      </param>
    </parameters>
    <parameters name="SUCT_">
      <param humanName="Pressure safety factor: set-point = Ks dp_min" name="SUCT_KS" documentation="Pressure safety factor: set-point = Ks dp_min. T2. Over MAVLink only at or above Ks_min, and only where Ks dp_min stays within what the fan can produce on every heading. Parameter file and --set: Ks." user="Standard">
        <field name="Range">1 10</field>
      </param>
      <param humanName="Floor of Ks for a ground station" name="SUCT_KS_MIN" documentation="Floor of Ks for a ground station. Chosen: the model's errors the margin must cover, a 20% lower mu and the 15% leakage variation (leak_amp), multiply to 1.38. Parameter file and --set: Ks_min. Read-only over MAVLink: the floor of the safety factor." user="Advanced">
        <field name="Range">1 10</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Longitudinal acceleration the safe pressure must support,..." name="SUCT_A_MAX" documentation="Longitudinal acceleration the safe pressure must support, in g. Paper 2.3. Parameter file and --set: a_max_g. Read-only over MAVLink: the reading of dp_min, the suction floor every set-point is built on." user="Advanced">
        <field name="Units">g</field>
        <field name="Range">0 2</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Traction condition of dp_min: 'summed' is the paper's..." name="SUCT_DPMIN_FORM" documentation="Traction condition of dp_min: 'summed' is the paper's summed-traction form; 'per_track' requires the lighter track alone to carry its share (docs/model.md section 5). Parameter file and --set: dp_min_form. Read-only over MAVLink: the reading of dp_min, the suction floor every set-point is built on." user="Advanced">
        <field name="ReadOnly">True</field>
        <values>
          <value code="0">summed</value>
          <value code="1">per_track</value>
        </values>
      </param>
      <param humanName="'paper': Ks dp_min(psi, gamma) with worst-case acceleration..." name="SUCT_SETPOINT" documentation="'paper': Ks dp_min(psi, gamma) with worst-case acceleration at every instant. 'traction': Ks times the pressure that covers the traction the trajectory controller asks for now (plus a_min_g), never below the static conditions times Ks. Parameter file and --set: pressure_setpoint." user="Standard">
        <values>
          <value code="0">paper</value>
          <value code="1">traction</value>
        </values>
      </param>
      <param humanName="Set-point floor while the reference turns (arcs, circles,..." name="SUCT_TURN_FLOOR" documentation="Set-point floor while the reference turns (arcs, circles, pivots). 'mean': at least Ks times the mean of dp_min over all headings, so the chamber does not dip where only the steering condition binds: there the tracks' lateral friction use reached 0.6 and the sideslip of a skid turn is least predictable (paper circle: settling 30.7 -&gt; 7.5 s for 6% more fan effort, docs/design.md). 'off': the set-point rule alone (the paper's). Ours. Parameter file and --set: turn_pressure_floor." user="Standard">
        <values>
          <value code="0">mean</value>
          <value code="1">off</value>
        </values>
      </param>
      <param humanName="Reading of dp_min's steering condition" name="SUCT_DPMIN_STEER" documentation="Reading of dp_min's steering condition. 'balance': (G cos(gamma) |cos psi| + mu_t G sin(gamma)) / ((mu_t + mu_delta_t/k_s) Ap), from the lateral balance the paper writes before it (eq. 33, F1' + F2' = G cos(gamma) cos(psi) + m a_y). 'printed': eq. 34-35 as printed, G cos(gamma) |sin psi| / ((mu + mu_delta/k_s) Ap), which vanishes heading sideways where the lateral load is largest. Ours: 'balance' (docs/reproduction.md, readings of the paper). Parameter file and --set: dp_min_steering. Read-only over MAVLink: the reading of dp_min, the suction floor every set-point is built on." user="Advanced">
        <field name="ReadOnly">True</field>
        <values>
          <value code="0">balance</value>
          <value code="1">printed</value>
        </values>
      </param>
      <param humanName="Reading of dp_min's lengthwise tipping term" name="SUCT_DPMIN_TIP" documentation="Reading of dp_min's lengthwise tipping term. 'derived': 6(n-1)/((n+1) l), from the support-wheel load of eq. 31 times 2n; 'printed': 2(n-1)/((n+1) l) as eq. 32 and 35 print it. Ours: 'derived'. Parameter file and --set: dp_min_tipping. Read-only over MAVLink: the reading of dp_min, the suction floor every set-point is built on." user="Advanced">
        <field name="ReadOnly">True</field>
        <values>
          <value code="0">derived</value>
          <value code="1">printed</value>
        </values>
      </param>
      <param humanName="Raise the suction set-point when the tracks slip more than..." name="SUCT_GRIP" documentation="Raise the suction set-point when the tracks slip more than the estimator's model explains (companion/grip_boost.py); 'off': the paper's set-point. Ours. Parameter file and --set: grip_boost. Read-only over MAVLink: the grip boost only raises suction: nothing remote may lower it." user="Advanced">
        <field name="ReadOnly">True</field>
        <values>
          <value code="0">on</value>
          <value code="1">off</value>
        </values>
      </param>
      <param humanName="Track slip beyond the estimator's prior above which the..." name="SUCT_GRIP_SLIP" documentation="Track slip beyond the estimator's prior above which the boost rises. Chosen: above the 0.097 the 21 shipped scenarios reach on the nominal plant. Parameter file and --set: grip_slip_ref. Read-only over MAVLink: the grip boost only raises suction: nothing remote may lower it." user="Advanced">
        <field name="Range">0 10</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Boost per unit of slip beyond grip_slip_ref" name="SUCT_GRIP_SLIP_G" documentation="Boost per unit of slip beyond grip_slip_ref. Chosen: 0.1 of slip beyond it is +0.5. Parameter file and --set: grip_slip_gain. Read-only over MAVLink: the grip boost only raises suction: nothing remote may lower it." user="Advanced">
        <field name="Range">0 100</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Lateral speed beyond the skid turn's above which the boost..." name="SUCT_GRIP_VY" documentation="Lateral speed beyond the skid turn's above which the boost rises. Chosen: above the nominal plant's 10.6 mm/s peak (start-up turns). Parameter file and --set: grip_vy_ref_mps. Read-only over MAVLink: the grip boost only raises suction: nothing remote may lower it." user="Advanced">
        <field name="Units">m/s</field>
        <field name="Range">0 1</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Boost per m/s of lateral speed beyond grip_vy_ref_mps" name="SUCT_GRIP_VY_G" documentation="Boost per m/s of lateral speed beyond grip_vy_ref_mps. Chosen: 10 mm/s beyond it is +0.5. Parameter file and --set: grip_vy_gain. Read-only over MAVLink: the grip boost only raises suction: nothing remote may lower it." user="Advanced">
        <field name="Units">1/(m/s)</field>
        <field name="Range">0 1000</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Time constant of the low-pass on both slip signals" name="SUCT_GRIP_TAU" documentation="Time constant of the low-pass on both slip signals. Parameter file and --set: grip_tau_s. Read-only over MAVLink: the grip boost only raises suction: nothing remote may lower it." user="Advanced">
        <field name="Units">s</field>
        <field name="Range">0.01 60</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Largest boost" name="SUCT_GRIP_MAX" documentation="Largest boost. Chosen: Ks x 1.5 = 3 held every run of the robustness campaign that slid at Ks = 2 (docs/design.md). Parameter file and --set: grip_boost_max. Read-only over MAVLink: the grip boost only raises suction: nothing remote may lower it." user="Advanced">
        <field name="Range">1 10</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Boost floor from a new path's start until the robot has..." name="SUCT_GRIP_START" documentation="Boost floor from a new path's start until the robot has converged onto it (the start-up turn asks the most traction, before the tracks' slip is evidence); 1: none. Chosen: the cap, grip_boost_max. Parameter file and --set: grip_start_boost. Read-only over MAVLink: the grip boost only raises suction: nothing remote may lower it." user="Advanced">
        <field name="Range">1 10</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Lateral error within which the robot counts as converged..." name="SUCT_GRIP_WIN" documentation="Lateral error within which the robot counts as converged onto the path. Chosen inside adapt_window_m; the one value flown on the campaign (docs/design.md). Parameter file and --set: grip_start_window_m. Read-only over MAVLink: the grip boost only raises suction: nothing remote may lower it." user="Advanced">
        <field name="Units">m</field>
        <field name="Range">0 10</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Time within grip_start_window_m before the start-up floor..." name="SUCT_GRIP_SETTLE" documentation="Time within grip_start_window_m before the start-up floor comes down. Chosen: the one value flown on the campaign. Parameter file and --set: grip_start_settle_s. Read-only over MAVLink: the grip boost only raises suction: nothing remote may lower it." user="Advanced">
        <field name="Units">s</field>
        <field name="Range">0 600</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Time over which the start-up floor comes down to 1 (the..." name="SUCT_GRIP_RAMP" documentation="Time over which the start-up floor comes down to 1 (the set-point's own fall is rate limited too, setpoint_rate_limit_pa_s). Parameter file and --set: grip_start_ramp_s. Read-only over MAVLink: the grip boost only raises suction: nothing remote may lower it." user="Advanced">
        <field name="Units">s</field>
        <field name="Range">0 600</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Once converged, lateral error (low-passed over grip_tau_s)..." name="SUCT_GRIP_CRP" documentation="Once converged, lateral error (low-passed over grip_tau_s) beyond which the boost rises: the robot creeping off the path sideways is grip short of the model's. Chosen: with 3 cm and 10 per metre 39 of 71 campaign rows passed the tail band, 47 with these (docs/design.md). Parameter file and --set: grip_creep_ref_m. Read-only over MAVLink: the grip boost only raises suction: nothing remote may lower it." user="Advanced">
        <field name="Units">m</field>
        <field name="Range">0 10</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Boost per metre of lateral error beyond grip_creep_ref_m" name="SUCT_GRIP_CRP_G" documentation="Boost per metre of lateral error beyond grip_creep_ref_m. Chosen: 2.5 cm beyond it is +0.5. Parameter file and --set: grip_creep_gain. Read-only over MAVLink: the grip boost only raises suction: nothing remote may lower it." user="Advanced">
        <field name="Units">1/m</field>
        <field name="Range">0 1000</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="With pressure_setpoint='traction': factor on the pressure..." name="SUCT_TRAC_MARGIN" documentation="With pressure_setpoint='traction': factor on the pressure the traction asked now needs (the paper's Ks = 2 stays on the static conditions). Chosen: covers the one-tick lag of the asked forces and a 20% error in mu. Parameter file and --set: traction_margin." user="Standard">
        <field name="Range">1 10</field>
      </param>
      <param humanName="With pressure_setpoint='traction': acceleration reserve..." name="SUCT_TRAC_A_MIN" documentation="With pressure_setpoint='traction': acceleration reserve always kept on top of the current demand. Chosen: covers the set-point rate limits of the trajectory controller. Parameter file and --set: traction_a_min_g." user="Standard">
        <field name="Units">g</field>
        <field name="Range">0 2</field>
      </param>
    </parameters>
    <parameters name="PID_">
      <param humanName="PID proportional gain Tp (sprocket rad/s per rad)" name="PID_TP" documentation="PID proportional gain Tp (sprocket rad/s per rad). Chosen by tuning on the EKF (sitl/tuning.py). Parameter file and --set: pid_Tp." user="Standard">
        <field name="Units">rad/s per rad</field>
        <field name="Range">0 1000</field>
      </param>
      <param humanName="PID integral time Ti" name="PID_TI" documentation="PID integral time Ti. Chosen by tuning on the EKF. Parameter file and --set: pid_Ti." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.01 10000</field>
      </param>
      <param humanName="PID derivative time Td" name="PID_TD" documentation="PID derivative time Td. Chosen by tuning on the EKF. Parameter file and --set: pid_Td." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0 100</field>
      </param>
      <param humanName="Cross-track term k_ey in e_delta = e_psi + atan(k_ey ey / v)" name="PID_K_EY" documentation="Cross-track term k_ey in e_delta = e_psi + atan(k_ey ey / v). Chosen by tuning on the EKF. Parameter file and --set: pid_k_ey." user="Standard">
        <field name="Units">1/s</field>
        <field name="Range">0 100</field>
      </param>
      <param humanName="Along-track term k_ex of the sprocket speed" name="PID_K_EX" documentation="Along-track term k_ex of the sprocket speed. Chosen by tuning on the EKF. Parameter file and --set: pid_k_ex." user="Standard">
        <field name="Units">rad/s per m</field>
        <field name="Range">0 1000</field>
      </param>
    </parameters>
    <parameters name="TEL_">
      <param humanName="ATTITUDE rate; 0 = off" name="TEL_ATTITUDE" documentation="ATTITUDE rate; 0 = off. Parameter file and --set: tel_attitude_hz." user="Standard">
        <field name="Units">Hz</field>
        <field name="Range">0 100</field>
      </param>
      <param humanName="LOCAL_POSITION_NED and GLOBAL_POSITION_INT rate; 0 = off" name="TEL_POSITION" documentation="LOCAL_POSITION_NED and GLOBAL_POSITION_INT rate; 0 = off. Parameter file and --set: tel_position_hz." user="Standard">
        <field name="Units">Hz</field>
        <field name="Range">0 100</field>
      </param>
      <param humanName="SYS_STATUS rate; 0 = off" name="TEL_STATUS" documentation="SYS_STATUS rate; 0 = off. Parameter file and --set: tel_status_hz." user="Standard">
        <field name="Units">Hz</field>
        <field name="Range">0 50</field>
      </param>
      <param humanName="SCALED_PRESSURE (chamber dp) and NAMED_VALUE_FLOAT..." name="TEL_PRESSURE" documentation="SCALED_PRESSURE (chamber dp) and NAMED_VALUE_FLOAT DP_SP/DP_MIN/DP_MARGIN rate; 0 = off. Parameter file and --set: tel_pressure_hz." user="Standard">
        <field name="Units">Hz</field>
        <field name="Range">0 100</field>
      </param>
      <param humanName="NAMED_VALUE_FLOAT TRK_L/TRK_R (sprocket rad/s) and FAN_RPM..." name="TEL_OUTPUTS" documentation="NAMED_VALUE_FLOAT TRK_L/TRK_R (sprocket rad/s) and FAN_RPM rate; 0 = off. Parameter file and --set: tel_outputs_hz." user="Standard">
        <field name="Units">Hz</field>
        <field name="Range">0 100</field>
      </param>
      <param humanName="MISSION_CURRENT rate (also sent on change)" name="TEL_MISSION" documentation="MISSION_CURRENT rate (also sent on change). Parameter file and --set: tel_mission_hz." user="Standard">
        <field name="Units">Hz</field>
        <field name="Range">0 50</field>
      </param>
    </parameters>
    <parameters name="FS_">
      <param humanName="Ground-station heartbeat lost for this long while armed..." name="FS_GCS_TIMEOUT" documentation="Ground-station heartbeat lost for this long while armed (after one was heard): GCS failsafe. Parameter file and --set: fs_gcs_timeout_s." user="Standard">
        <field name="Units">s</field>
        <field name="Range">0.5 600</field>
      </param>
      <param humanName="Action of the GCS failsafe: 'hold' (tracks stopped, suction..." name="FS_GCS_ACTION" documentation="Action of the GCS failsafe: 'hold' (tracks stopped, suction at its set-point), 'stop' (tracks stopped, full suction), 'none' (report only). Parameter file and --set: fs_gcs_action. Read-only over MAVLink: a failsafe's action or persistence: what keeps the robot on the wall when something fails." user="Advanced">
        <field name="ReadOnly">True</field>
        <values>
          <value code="0">hold</value>
          <value code="1">stop</value>
          <value code="2">none</value>
        </values>
      </param>
      <param humanName="A failsafe condition must persist this long before it acts..." name="FS_PERSIST" documentation="A failsafe condition must persist this long before it acts (ArduPilot Rover: 1.5 s). Parameter file and --set: fs_persist_s. Read-only over MAVLink: a failsafe's action or persistence: what keeps the robot on the wall when something fails." user="Advanced">
        <field name="Units">s</field>
        <field name="Range">0 60</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Action when the estimator reports FAILED health" name="FS_EKF_ACTION" documentation="Action when the estimator reports FAILED health. Parameter file and --set: fs_ekf_action. Read-only over MAVLink: a failsafe's action or persistence: what keeps the robot on the wall when something fails." user="Advanced">
        <field name="ReadOnly">True</field>
        <values>
          <value code="0">hold</value>
          <value code="1">stop</value>
          <value code="2">none</value>
        </values>
      </param>
      <param humanName="Action when the chamber dp stays below dp_min" name="FS_DP_ACTION" documentation="Action when the chamber dp stays below dp_min. Parameter file and --set: fs_dp_action. Read-only over MAVLink: a failsafe's action or persistence: what keeps the robot on the wall when something fails." user="Advanced">
        <field name="ReadOnly">True</field>
        <values>
          <value code="0">hold</value>
          <value code="1">stop</value>
          <value code="2">none</value>
        </values>
      </param>
      <param humanName="Persistence of the suction failsafe (shorter: a robot below..." name="FS_DP_PERSIST" documentation="Persistence of the suction failsafe (shorter: a robot below dp_min may slide). Parameter file and --set: fs_dp_persist_s. Read-only over MAVLink: a failsafe's action or persistence: what keeps the robot on the wall when something fails." user="Advanced">
        <field name="Units">s</field>
        <field name="Range">0 60</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Action when a device aboard is silent for fs_dev_silent_s..." name="FS_DEV_ACTION" documentation="Action when a device aboard is silent for fs_dev_silent_s or reports a fault (its driver's fault, companion/device_health.py): 'hold' (tracks stopped, suction at its set-point), 'stop' (and full suction) or 'none' (report only); never lowers the fan. Parameter file and --set: fs_dev_action. Read-only over MAVLink: a failsafe's action or persistence: what keeps the robot on the wall when something fails." user="Advanced">
        <field name="ReadOnly">True</field>
        <values>
          <value code="0">hold</value>
          <value code="1">stop</value>
          <value code="2">none</value>
        </values>
      </param>
      <param humanName="A device with no good reading for this long is silent (its..." name="FS_DEV_SILENT" documentation="A device with no good reading for this long is silent (its health bit clears, the device failsafe counts it). Chosen: 25 periods of the slowest device aboard (50 Hz); the estimator's own timeouts (ekf_*_timeout_s) already report the shorter gaps. Parameter file and --set: fs_dev_silent_s. Read-only over MAVLink: a failsafe's action or persistence: what keeps the robot on the wall when something fails." user="Advanced">
        <field name="Units">s</field>
        <field name="Range">0.05 60</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="Action when the estimate is beyond the geofence (the wall,..." name="FS_FENCE_ACTION" documentation="Action when the estimate is beyond the geofence (the wall, or the fence uploaded within it): 'hold', 'stop' or 'none'; the fan stays on in every case. Parameter file and --set: fs_fence_action. Read-only over MAVLink: a failsafe's action or persistence: what keeps the robot on the wall when something fails." user="Advanced">
        <field name="ReadOnly">True</field>
        <values>
          <value code="0">hold</value>
          <value code="1">stop</value>
          <value code="2">none</value>
        </values>
      </param>
      <param humanName="Persistence of the fence failsafe" name="FS_FENCE_PERSIST" documentation="Persistence of the fence failsafe. Chosen: 0.5 s, 2.5 cm at the mission speed. Parameter file and --set: fs_fence_persist_s. Read-only over MAVLink: a failsafe's action or persistence: what keeps the robot on the wall when something fails." user="Advanced">
        <field name="Units">s</field>
        <field name="Range">0 60</field>
        <field name="ReadOnly">True</field>
      </param>
      <param humanName="The estimate may be this far beyond the fence before it..." name="FS_FENCE_MARGIN" documentation="The estimate may be this far beyond the fence before it counts as a breach (position noise). Chosen: 5 cm, one sigma of a raw UWB fix (uwb_sigma_m); the estimate is tighter, and the persistence rides out the rest. Parameter file and --set: fs_fence_margin_m. Read-only over MAVLink: a failsafe's action or persistence: what keeps the robot on the wall when something fails." user="Advanced">
        <field name="Units">m</field>
        <field name="Range">0 1</field>
        <field name="ReadOnly">True</field>
      </param>
    </parameters>
  </libraries>
</paramfile>
