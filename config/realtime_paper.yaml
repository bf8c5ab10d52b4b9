# Free-running at the paper's gains (Lambda1 = Lambda2 = 500, paper.yaml's
# learning rates) with command-delay compensation: rfnn sim --free-running
# --params-file config/realtime_paper.yaml (with ros2 run: --params-file
# config/paper.yaml --params-file config/realtime_paper.yaml).
#
# The command for state k acts on the plant 0.3-2 ms after t_k; without
# compensation Lambda = 500 chatters at half a step of extra delay and diverges
# at one (MODEL.md section 4). Chosen in the in-process emulation
# (rfnn_control/tools/experiments/transport.py); the numbers and where the line is:
# docs/performance.md, "Holding the paper's gains free-running".
# config/realtime.yaml stays the conservative preset (Lambda = 100) for a
# loaded host whose command latency leaves the range below.
plant_node:
  ros__parameters:
    lockstep: false
    real_time_factor: 1.0
    # at Lambda = 500 the safe (zero) torque after a late command is what hurts:
    # replaying a recorded 60 s run, hold 3 ms gives 1.1e-5 / 1.5e-5 rad RMS,
    # 20-50 ms 1.3e-6 / 5.8e-7 (lockstep's level); stalls up to 50 ms then
    # recover (docs/performance.md); realtime.yaml keeps 3 ms for Lambda = 100
    hold_timeout: 0.05

controller_node:
  ros__parameters:
    # paper.yaml's gains and learning rates, restated: rfnn sim --free-running
    # applies realtime.yaml (Lambda = 100, slower learning) before this file
    Lambda1: [500.0, 500.0]
    Lambda2: [500.0, 500.0]
    y2_scale: [1.0e-3, 1.0e-3]
    J_deadzone: 1.0e+5
    # the law acts on the state predicted over the command's age, identified
    # online among 0, 0.5, .. 2 ms (core/delay_compensation.py): a fixed age
    # holds only within about +-0.5 ms of the true one
    delay_compensation: "identified"
    command_age: 0.002
    # the RFNN's velocity inputs saturate (tanh) at 0.01 rad/s in paper.yaml:
    # behind any delay the network then acts as a relay; 0.1 rad/s (0.01 rad
    # on the positions) scales the memberships to the inputs (not a gain)
    input_scale: [1.0e-2, 0.1, 1.0e-2, 0.1]
    # the deadzone width to learn is chosen by the measured joint torque's
    # sign: the command in force is not the previous one across a transport
    deadzone_selector: "effort"
    # joint 2's actuator has no deadzone (Table 2): its width estimate is held
    # at 0; learnt behind a delay it drifts to ~5 Nm and the pre-compensator
    # (28) becomes a relay that sustains a 93 Hz, 5 urad limit cycle on joint 2
    d_max: [200.0, 0.0]
