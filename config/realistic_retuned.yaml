# Beyond the paper: gains lowered for config/realistic.yaml (loaded after it).
# MODEL.md 4: Lambda <= 400 survives one sample of delay; with the velocity filter's
# lag on top, 250 is the highest of 250/300 every model-based law survives, and
# omega = 150 rad/s the highest of 100/150/200 for PID_FF (docs/model.md).
controller_node:
  ros__parameters:
    Lambda1: [250.0, 250.0]
    Lambda2: [250.0, 250.0]
    pid_omega: [150.0, 150.0]
