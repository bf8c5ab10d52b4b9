# The realistic mode: free-running plant on the wall clock (rfnn sim
# --free-running applies this file on top of paper.yaml; with ros2 run, pass
# it after paper.yaml: --params-file config/paper.yaml --params-file
# config/realtime.yaml).
#
# Across processes the command for state k reaches the plant a fraction of a
# step late (0.2-0.5 ms typical here, more under load), so it acts over part of
# [t_k, t_{k+1}] only and sometimes a step later. MODEL.md section 4: with
# Lambda = 500 one sample of delay diverges; Lambda <= 400 survives one
# sample, <= 250 two; in-process tests of whole-sample delays give Lambda = 100
# stable up to three samples (docs/nodes.md). These gains keep the loop stable
# with the latency measured here.
plant_node:
  ros__parameters:
    lockstep: false
    real_time_factor: 1.0

controller_node:
  ros__parameters:
    Lambda1: [100.0, 100.0]
    Lambda2: [100.0, 100.0]
