# The fair comparison (issue 21): every controller tuned by Optuna on the same budget, under
# the paper's conditions and under config/realistic.yaml, then judged on held-out plants.
# Robust objective: the worst, over a trial's training runs (Cases I and II x 2 plant draws x
# the condition's delay and one extra step), of the whole-run RMS error of both links.
# Held out: 12 other plant draws and another controller seed, the condition as it is.
# Run: rfnn tune fair-comparison --out runs/fair   (docs/tuning.md; < 10 min on 2 cores)
name: fair-comparison
description: >
  Every controller tuned on the same budget (96 TPE trials each, per condition) under the
  paper's conditions and under config/realistic.yaml; robust objective (worst over the
  training draws and one extra step of command delay); ranked on 12 held-out plants.
duration: 3.0
cases: [I, II]
controllers: [PD, RFNN, RFNN_WFO, RFNN_WDO, RFNN_WDFO, CT_LuGre, PID_FF, IDEAL]
tune:
  trials: 96
  sampler: tpe
  seed: 2011
  parallel: 2
  conditions:
    paper: {}
    # the deadzone estimator's selector is a structural choice, not a gain: under one step of
    # delay the 'command' selector reads the wrong command (docs/model.md, realistic sensing)
    realistic: {params_files: [realistic.yaml], set: {controller_node.deadzone_selector: effort}}
  objective:
    metric: [rms_1, rms_2]
    aggregate: worst
    chatter_penalty: 10.0         # x10 on a chattering run (the rows' chatter flag)
  train:
    extra_delay_steps: [0, 1]     # one extra step of command delay: a training condition
    seeds: [1]
    monte_carlo: &plants
      n: 2
      seed: 21
      parameters:                 # config/studies/robustness.yaml's plant uncertainty
        plant_node.sigma0: {uniform: [0.7, 1.3], relative: true}
        plant_node.sigma1: {uniform: [0.7, 1.3], relative: true}
        plant_node.sigma2: {uniform: [0.7, 1.3], relative: true}
        plant_node.Ts: {uniform: [0.7, 1.3], relative: true, group: stribeck}
        plant_node.Tc: {uniform: [0.7, 1.3], relative: true, group: stribeck}
        plant_node.deadzone_plus: {uniform: [0.5, 1.5], relative: true}
        plant_node.deadzone_minus: {uniform: [0.5, 1.5], relative: true}
        plant_node.m2: {uniform: [0.0, 1.0], add: true}
  heldout:
    seeds: [2]
    monte_carlo:
      <<: *plants
      n: 12
      seed: 2111
