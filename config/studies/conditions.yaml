# How much of the paper's accuracy survives a real arm? One condition at a
# time (the others ideal): encoder resolution, the velocity estimate, a
# command delay of 0-5 steps and angle noise, per controller, at the paper's
# gains (config/paper.yaml) and at the realtime gains (config/realtime.yaml's
# controller_node section). Errors are of the true joint angles.
# Run: rfnn study conditions --out runs/conditions   (docs/studies.md)
name: conditions
description: >
  RMS against encoder resolution, velocity estimate, command delay and noise,
  one at a time, per controller, at the paper's and the realtime gains, Case I.
duration: 5.0
cases: [I]
controllers: [PD, RFNN, RFNN_WFO, RFNN_WDO, RFNN_WDFO, CT_LuGre, PID_FF, IDEAL]
variants:
  paper: {}
  realtime:
    controller_node.Lambda1: [100.0, 100.0]
    controller_node.Lambda2: [100.0, 100.0]
    controller_node.input_scale: [1.0e-2, 0.1, 1.0e-2, 0.1]
    controller_node.y2_scale: [1.0e-2, 1.0e-2]
    controller_node.deadzone_selector: effort
    controller_node.J_deadzone: 1.0e+4
one_at_a_time:
  plant_node.encoder_counts_per_rev: [0, 1048576, 65536, 16384, 4096]
  plant_node.velocity_estimate: ['true', difference, filtered]
  plant_node.command_delay_steps: [0, 1, 2, 3, 4, 5]
  plant_node.position_noise_std: [0.0, 1.0e-6, 1.0e-5, 1.0e-4]
report:
  - kind: sweep
    title: RMS y1 link 1 against the encoder resolution
    x: plant_node.encoder_counts_per_rev
    x_label: encoder counts per revolution (0 = ideal)
    metric: rms_after_1
    where: {plant_node.velocity_estimate: 'true', plant_node.command_delay_steps: 0,
            plant_node.position_noise_std: 0.0}
  - kind: sweep
    title: RMS y1 link 1 against the velocity estimate
    x: plant_node.velocity_estimate
    metric: rms_after_1
    where: {plant_node.encoder_counts_per_rev: 0, plant_node.command_delay_steps: 0,
            plant_node.position_noise_std: 0.0}
  - kind: sweep
    title: RMS y1 link 1 against the command delay
    x: plant_node.command_delay_steps
    x_label: command delay (steps of 1 ms)
    metric: rms_after_1
    where: {plant_node.encoder_counts_per_rev: 0, plant_node.velocity_estimate: 'true',
            plant_node.position_noise_std: 0.0}
  - kind: sweep
    title: RMS y1 link 1 against the angle noise
    x: plant_node.position_noise_std
    x_label: angle noise std (rad)
    metric: rms_after_1
    where: {plant_node.encoder_counts_per_rev: 0, plant_node.velocity_estimate: 'true',
            plant_node.command_delay_steps: 0}
  - {kind: divergence}
