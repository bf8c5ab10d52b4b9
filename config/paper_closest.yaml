# The closest configuration to Table 3 that the calibration found (docs/model.md,
# "Calibration against Table 3"): one set-up for the four RFNN controllers, loaded on
# top of config/paper.yaml. Written by
#   python -m rfnn_control.tools.experiments.calibrate preset --start '<point>'
# Distance to the paper's eight entries at 5.0 s, Case I: worst |log10| 0.85
# (7.0x), mean 0.44. Table 3 here (link 1 / link 2):
# RFNN: 0.00205 / 4.73e-05 rad (paper 0.003 / 0.000262)
# RFNN_WFO: 0.00216 / 2.17e-05 rad (paper 0.0028 / 8.97e-06)
# RFNN_WDO: 0.000398 / 4.72e-05 rad (paper 0.000372 / 0.000262)
# RFNN_WDFO: 0.000514 / 2.06e-05 rad (paper 0.000173 / 2.93e-06)

controller_node:
  ros__parameters:
    # Lambda2 = 200: not given; the constrained case prints 10, Lambda1 = 500; above 1000 one
    #   sample of delay or less destabilises (MODEL.md section 4)
    Lambda2: [200.0, 200.0]
    # M_bar_1 = 0.03: factor on the joint-1 inertia: the paper has no explicit feedback (factor
    #   0, the RFNN makes it all, diverges here) up to the inertia itself; above 1.5 the sampled
    #   loop diverges at Lambda = 500
    # M_bar_2 = 1.28: as M_bar_1, joint 2
    M_bar: [0.117, 0.6144]
    # y2_scale_1 = 0.27: rad/s: the learning error y2/y2_scale sets the RFNN rates against the
    #   paper's eta = 0.5; 1e-4 is the steady y2, 1 a learning that barely acts
    # y2_scale_2 = 0.014: as y2_scale_1
    y2_scale: [0.27, 0.014]
    # output_scale = 0.25: factor on (100, 20) N m per unit output: the torque the network can
    #   make; the paper gives no output scale
    output_scale: [25.0, 5.0]
    # input_scale = 3.7: factor on (1 mrad, 10 mrad/s): 'initialised within the maximum value of
    #   each input' - from the steady error (0.1) to the transient's (100)
    input_scale: [0.0037, 0.037, 0.0037, 0.037]
    # observer_start = 0.75: initial sigma_hat, a_hat as a fraction of Table 2: Fig. 7e-h shows
    #   them converging from below; 1.0 = started at the nominal values
    sigma0_hat0: [581.25, 392.25]
    # observer_start = 0.75 (above)
    sigma3_hat0: [12090.0, 4707.0]
    # observer_start = 0.75 (above)
    sigma4_hat0: [39.6, 12.75]
    # observer_start = 0.75 (above)
    a_hat0: [0.225, 0.375]
    # observer_gain = 0.01: factor on the y2-driven adaptation gains (paper.yaml): not given
    eta_sigma0: 100000.0
    # observer_gain = 0.01 (above)
    eta_sigma3: 10000000.0
    # observer_gain = 0.01 (above)
    eta_sigma4: 1000.0
    # observer_gain = 0.01 (above)
    eta_a: 0.0001
    # J_deadzone = 2300: deadzone width adaptation gain (46): not given
    J_deadzone: 2300.0
    # d_max_2 = 0: Table 2 gives a deadzone on joint 1 only: an estimator on joint 1 only (0) or
    #   on both (200)
    d_max: [200.0, 0.0]

plant_node:
  ros__parameters:
    # friction_model = elasto_plastic_constant_alpha: the plant's friction model is not stated
    #   (MODEL.md section 2)
    friction_model: "elasto_plastic_constant_alpha"
    # command_delay_steps = 0: the paper idealises a zero-delay sampled loop; one sample of
    #   delay is what a digital controller has
    command_delay_steps: 0
