# Beyond the paper: the conditions of a real arm, loaded on top of config/paper.yaml
# (rfnn sim --params-file / rfnn reproduce's beyond-the-paper table; docs/model.md).
# The controllers keep the paper's gains: at Lambda = 500 one step of command delay
# is beyond their stability margin (MODEL.md 4); config/tuned/realistic/<controller>.yaml
# (rfnn tune fair-comparison) holds each controller's own gains for these conditions.
plant_node:
  ros__parameters:
    encoder_counts_per_rev: 1048576   # 2^20 counts: 6.0e-6 rad resolution
    velocity_estimate: "filtered"     # backward difference of the measured angles ...
    velocity_filter_hz: 200.0         # ... through a 200 Hz first-order low-pass
    command_delay_steps: 1            # the command from state k acts from step k + 1
    drive_torque_limit: [200.0, 40.0] # N m peak per drive, clipped (docs/model.md,
                                      # "Drive torque limits"): 1.2x the circle's peak
                                      # command on joint 1 (gravity + the 60 N m deadzone),
                                      # 3x on joint 2
