# Beyond the paper: gains lowered for config/realistic.yaml (loaded after it).
# MODEL.md 4: Lambda <= 400 survives one sample of delay; with the velocity filter's
# lag on top, 250 is the highest of 250/300 every model-based law survives, and
# omega = 150 rad/s the highest of 100/150/200 for PID_FF (docs/model.md).
controller_node:
  ros__parameters:
    Lambda1: [250.0, 250.0]
    Lambda2: [250.0, 250.0]
    pid_omega: [150.0, 150.0]
    # RFNN and deadzone-estimator settings for realistic sensing (docs/model.md,
    # "Settings for realistic sensing"): the measured y2 carries ~2.6e-3 rad/s RMS of
    # encoder noise, so the paper's y2_scale of 1e-3 rad/s feeds the network a learning
    # error of pure noise; J_deadzone 1e5 pumps all four widths to d_max within 35-250 ms;
    # and with one step of delay the selector must be the measured torque's sign, not the
    # previous command's
    y2_scale: [1.0e-2, 1.0e-2]        # rad/s: ~4x the measured noise of y2
    eta: 0.01                         # learning gain eta / y2_scale 1 (the paper's: 500)
    deadzone_selector: "effort"       # the sign of the torque in force over the last step
    J_deadzone: 100.0                 # 1e-3 of the paper's: the widths follow, not pump
