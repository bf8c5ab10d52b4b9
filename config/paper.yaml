# The single source of truth for parameters, in ROS 2 `ros__parameters` form.
# Read by the nodes (--ros-args --params-file config/paper.yaml) and by the
# in-process simulator (rfnn_control.core.params.load_config). Defaults are the
# values of Park & Han (2011); every [choose] of MODEL.md is documented in
# docs/model.md. What each parameter means, its unit and range: docs/parameters.md
# (generated from rfnn_control/core/params.py by `rfnn params`).

# Shared by every node: the arm's geometry and the sample period.
/**:
  ros__parameters:
    L1: 1.0                 # m, Table 1
    L2: 0.8                 # m, Table 1
    dt: 0.001               # s, 1 kHz loop
    line_height: 1.0        # m, constrained task: L1 sin q1 + L2 sin(q1+q2) = 1 (106)
    joints: ["joint1", "joint2"]  # the joints of q1, q2 by name (ros2_controllers style)
    # stamps: state k is the one stamped k dt (the simulation); clock: the ROS clock, for an
    # arm on its own clock (config/ros2_control.yaml; docs/nodes.md, "Driving a ros2_control arm")
    time_base: "stamps"

plant_node:
  ros__parameters:
    task: "free"            # free | constrained (config/constrained.yaml sets it)
    case: "I"               # I | II | III_i | III_ii (config/cases.yaml)
    m1: 3.5                 # kg, Table 1
    m2: 0.75                # kg, Table 1
    g: 9.806                # m/s^2, Table 1
    q0: [-0.1403, 2.3549]   # rad, Section 5.1
    qdot0: [0.0, 0.0]       # rad/s
    # Joint friction, Table 2 (joint 1, joint 2)
    friction_model: "elasto_plastic_constant_alpha"  # lugre | elasto_plastic | elasto_plastic_constant_alpha | none
    sigma0: [775.0, 523.0]  # Nm/rad
    sigma1: [20.8, 12.0]    # Nm s/rad
    sigma2: [32.0, 5.0]     # Nm s/rad
    Ts: [25.1, 24.0]        # Nm, stiction
    Tc: [20.7, 17.6]        # Nm, Coulomb
    qdot_s: [0.13, 0.08]    # rad/s, Stribeck velocity
    a: [0.3, 0.5]           # constant adhesion value (constant-alpha model)
    z_ba_ratio: [0.5, 0.5]  # breakaway z_ba as a fraction of Tc/sigma0 (full adhesion map)
    # Actuator deadzone, Table 2: only joint 1 has one
    deadzone_plus: [60.5, 0.0]   # Nm
    deadzone_minus: [55.7, 0.0]  # Nm
    # Integrator: fixed-step RK4 with this many substeps per 1 ms step
    substeps: 2
    # Constrained task (Section 5.2): end effector on the line y = line_height,
    # free coordinate s = x along the line (m); contact friction, Table 4
    s0: 0.45                # m, initial position along the line
    contact_sigma0: 12797.0 # N/m
    contact_sigma1: 74.6    # N s/m
    contact_sigma2: 18.0    # N s/m
    contact_Fs: 4.2         # N
    contact_Fc: 3.6         # N
    contact_vs: 0.005       # m/s
    contact_a: 0.8
    # Run mode (ROS suite): lockstep waits for the command of each step
    lockstep: true
    real_time_factor: 0.0   # 0 = as fast as possible, 1.0 = wall clock
    command_timeout: 5.0    # s (wall) a lockstep plant waits before failing
    watchdog_timeout: 0.05  # s (wall) without commands before the safe command (reported)
    hold_timeout: 0.003     # s (wall) free-running: a command applies at most this long
                            # after it arrived, then the safe command
                            # (tools/experiments/transport.py)
    max_catch_up: 2.0       # free-running, behind the wall clock: steps at most this x real
                            # time until caught up (1 = never faster: the lag is dropped)
    safe_command: [0.0, 0.0]  # Nm applied by the watchdog (watchdog_action torque)
    watchdog_action: "hold"   # torque | hold | brake: free-running stop reaction (core/drive.py)
    hold_kp: [20000.0, 5000.0]  # Nm/rad, drive-level position hold
    hold_kd: [400.0, 60.0]      # Nm s/rad
    brake_torque: [100.0, 40.0] # Nm, holding torque of the joint brakes
    effort_limit: 10000.0   # Nm: commands beyond it are rejected as absurd
    drive_torque_limit: [0.0, 0.0]  # Nm, the drives' peak torque (clips; 0 = none)
    # Beyond the paper: conditions of a real arm (docs/model.md), all off here;
    # config/realistic.yaml switches a preset on
    encoder_counts_per_rev: 0     # 0 = ideal position; else quantized to 2 pi/counts
    velocity_estimate: "true"     # true | difference | filtered
    velocity_filter_hz: 200.0     # Hz, filtered only; below Nyquist 1/(2 dt)
    position_noise_std: 0.0       # rad, white noise on the measured angles
    noise_seed: 1
    command_delay_steps: 0        # the command from state k acts from step k + d
    actuator_lag_s: 0.0           # s, first-order lag before the deadzone

controller_node:
  ros__parameters:
    task: "free"
    controller: "RFNN_WDFO"  # PD | RFNN | RFNN_WFO | RFNN_WDO | RFNN_WDFO | CT_LuGre | PID_FF | IDEAL
    seed: 1                  # RFNN random initialisation
    Lambda1: [500.0, 500.0]  # Section 5.1
    Lambda2: [500.0, 500.0]  # [choose] not given in the paper
    # Explicit backstepping feedback: diagonal inertia-order gains (no model).
    M_bar: [3.9, 0.48]       # kg m^2 [choose]
    # Robust term (45): u_r = -(r^2+1)/(2 r^2) y2
    r: [0.5, 0.5]
    # RFNN (33)-(37): 4 inputs, 5 membership functions, 5 rules, 2 outputs
    eta: 0.5                 # eta_o = eta_f = eta_m = eta_s = eta_ij = eta_i
    wf_limit: 0.05           # |w_f| bound: the linear weights adapt a feedback gain, so they are projected
    input_scale: [1.0e-3, 1.0e-2, 1.0e-3, 1.0e-2]   # rad, rad/s: y1_1, dy1_1, y1_2, dy1_2
    output_scale: [100.0, 20.0]   # Nm per unit network output
    y2_scale: [1.0e-3, 1.0e-3]    # rad/s: learning error normalisation
    # Friction observer (24)-(26), (47)-(50); Stribeck curve assumed known.
    Ts_n: [25.1, 24.0]
    Tc_n: [20.7, 17.6]
    qdot_s_n: [0.13, 0.08]
    sigma0_hat0: [620.0, 418.4]   # 0.8 x Table 2
    sigma3_hat0: [12896.0, 5020.8]  # 0.8 x sigma0*sigma1
    sigma4_hat0: [42.24, 13.6]    # 0.8 x (sigma1+sigma2)
    a_hat0: [0.24, 0.4]           # 0.8 x a
    eta_sigma0: 1.0e+7
    eta_sigma3: 1.0e+9
    eta_sigma4: 1.0e+5
    eta_a: 1.0e-2
    estimate_bounds: [0.2, 5.0]   # projection of sigma_hat: [low, high] x initial value
    # y2: the measurable Lyapunov-derived laws (default). oracle: the printed
    # T~f-driven laws with the plant's true friction, in-process only (Fig. 7e-h).
    friction_adaptation: "y2"
    oracle_gain: 1.0e-3           # rad/s per Nm: scales T~f to y2's units in oracle mode
    # Deadzone width estimator (46)
    J_deadzone: 1.0e+5
    d_hat0: [0.0, 0.0]
    d_max: [200.0, 200.0]
    # which width learns: "command" = the sign of the controller's previous
    # command (lockstep); "effort" = the sign of the measured joint torque of
    # the last step (/joint_states effort), right whatever the transport delay
    deadzone_selector: "command"
    # After a gap of more than learning_max_gap steps between answered states
    # (a stalled controller behind a free-running plant; never in lockstep)
    # the RFNN and the deadzone widths pause for learning_pause states.
    learning_max_gap: 5
    learning_pause: 100
    precomp_smoothing: 0.0   # Nm; 0 = the paper's switch at u = 0
    # beyond the paper, free-running: predict the state over the command's age
    delay_compensation: "none"  # none | fixed | identified (core/delay_compensation.py)
    command_age: 0.002          # s: the fixed age, or the largest identified one
    # Constrained task: free coordinate s (m), Section 5.2
    c_Lambda1: 250.0
    c_Lambda2: 10.0            # [garbled] in the paper; docs/model.md
    c_M_bar: 2.12              # kg, the reduced inertia J1^T M J1 at s0 [choose]
    c_r: 0.5
    c_input_scale: [1.0e-3, 1.0e-2]   # m, m/s
    c_output_scale: 20.0       # N per unit network output
    c_y2_scale: 1.0e-2         # m/s
    c_Fs_n: 4.2
    c_Fc_n: 3.6
    c_vs_n: 0.005
    c_sigma0_hat0: 10237.6     # 0.8 x Table 4
    c_sigma3_hat0: 763723.0    # 0.8 x sigma0*sigma1
    c_sigma4_hat0: 74.08       # 0.8 x (sigma1+sigma2)
    c_a_hat0: 0.64
    c_eta_sigma0: 1.0e+7
    c_eta_sigma3: 1.0e+9
    c_eta_sigma4: 1.0e+5
    c_eta_a: 1.0e-2
    # Beyond the paper: the baselines' nominal model (docs/model.md). Here the
    # Table 1-2 values (exact in Case I); perturb these, not the plant's, for a
    # controller that knows its arm imperfectly.
    m1_n: 3.5
    m2_n: 0.75
    g_n: 9.806
    sigma0_n: [775.0, 523.0]   # CT_LuGre observer, Table 2 (Ts_n, Tc_n, qdot_s_n above)
    sigma1_n: [20.8, 12.0]
    sigma2_n: [32.0, 5.0]
    a_n: [0.3, 0.5]            # the plant's constant alpha; 1 = pure LuGre
    lugre_k: [1.0, 1.0]        # observer gain k (y2 in rad/s drives dz_hat/dt in rad/s)
    deadzone_plus_n: [60.5, 0.0]   # Nm, deadzone inverse of CT_LuGre and PID_FF
    deadzone_minus_n: [55.7, 0.0]
    pid_omega: [500.0, 500.0]      # rad/s: triple pole at -Lambda1, the backstepping bandwidth
    pid_integral_limit: [200.0, 200.0]  # Nm, anti-windup clamp
    # Driving an arm (docs/nodes.md): all off or not acting here, so lockstep equals
    # simulate(); config/ros2_control.yaml sets them for an arm on ros2_control's topics
    command_joints: ["joint1", "joint2"]  # the effort controller's joint order
    state_qos: "reliable"       # reliable | best_effort
    effort_limits: [0.0, 0.0]   # Nm, 0 = no output limit
    effort_rate_limits: [0.0, 0.0]  # Nm/s, 0 = no torque-rate limit
    approach_time: 0.0          # s, 0 = no smooth approach
    safe_command: [0.0, 0.0]    # Nm sent on a fault, then inactive
    state_timeout: 0.1          # s, time_base clock: no state this long is a fault
    reference_timeout: 1.0      # s a state may wait for its reference
    stamp_tolerance: 0.5        # s, time_base clock: |stamp - clock| beyond is rejected
    period_tolerance: 0.5       # the state period (median or mean): dt / 1.5 .. dt x 1.5
    position_min: [-1000.0, -1000.0]  # rad: state out of range below
    position_max: [1000.0, 1000.0]    # rad: state out of range above
    velocity_limits: [0.0, 0.0]  # rad/s, 0 = no check
    max_tracking_error: 0.0      # rad, 0 = no check

trajectory_node:
  ros__parameters:
    reference: "circle"      # circle | line
    circle_center: [0.5, 0.5]  # m, (103)
    circle_radius: 0.01        # m
    circle_omega: 1.45         # rad/s
    line_start: [0.51, 0.5]    # m
    line_end: [0.51, 0.52]     # m
    line_period: 4.0           # s, one back-and-forth
    line_phase: 0.0            # rad: p = start + (end-start)(1 - cos(2 pi t/period + phase))/2
    horizon: 100               # points (1 ms apart) per published trajectory
