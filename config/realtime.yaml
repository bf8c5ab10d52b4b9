# The realistic mode: free-running plant on the wall clock (rfnn sim
# --free-running applies this file on top of paper.yaml; with ros2 run, pass
# it after paper.yaml: --params-file config/paper.yaml --params-file
# config/realtime.yaml).
#
# Across processes the command for state k reaches the plant 0.3-1 ms after
# t_k (more under load), so it acts over part of [t_k, t_{k+1}] only and
# sometimes a step or more later; a loaded host stalls the controller for
# tens to hundreds of ms. Each setting below was chosen in the in-process
# emulation of this transport (rfnn_control/tools/experiments/transport.py,
# run_transport with latencies 0-1.9 ms, the measured latency mix and 0.1-0.4 s
# stalls); the numbers are in docs/performance.md, "Keeping the free-running
# loop stable".
plant_node:
  ros__parameters:
    lockstep: false
    real_time_factor: 1.0
    hold_timeout: 0.003     # a stale torque held through a stall drives the arm away

controller_node:
  ros__parameters:
    # MODEL.md section 4: Lambda = 500 diverges with one sample of delay;
    # 100 is stable with 0-1.9 ms of latency, 250 is not at 1-1.9 ms. The
    # conservative preset: it rides out stalls of 0.4 s. The paper's 500 with
    # delay compensation is config/realtime_paper.yaml (stalls up to ~20 ms)
    Lambda1: [100.0, 100.0]
    Lambda2: [100.0, 100.0]
    # the RFNN's velocity inputs saturate (tanh) at 0.01 rad/s in paper.yaml:
    # with a delay the network acts as a relay and the loop chatters at
    # +-200 Nm; 0.1 rad/s (and 0.01 rad on the position inputs) removes it
    input_scale: [1.0e-2, 0.1, 1.0e-2, 0.1]
    # the RFNN learns 10x slower against y2: behind a free-running plant the
    # controller skips 5-9 % of the states (a late wake-up answers only the
    # newest), and at paper.yaml's rate the network then drifts into a
    # +-200 Nm oscillation after ~10 s (replayed from a recording's latencies)
    y2_scale: [1.0e-2, 1.0e-2]
    # the deadzone width to learn is chosen by the measured joint torque's
    # sign (the command in force is not known to be the previous one), and
    # learns 10x slower: with the paper.yaml settings the widths pump up to
    # d_max (200 Nm, true 60.5 / 0) under any latency
    deadzone_selector: "effort"
    J_deadzone: 1.0e+4
