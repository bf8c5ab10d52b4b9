# The calibration against the paper's Table 3 (issue 25): one configuration shared by the four
# RFNN controllers, searched over the [choose] items of MODEL.md within ranges a reader of the
# paper could defend (each item's `why`), scored by its distance to Table 3's eight entries.
# One trial = the four controllers run, Case I, under the trial's numbers; its value is the
# worst |log10(ours / paper)| over the eight entries (docs/tuning.md, "Shared tunes").
# Run: rfnn tune paper-calibration --out runs/calibration --presets runs/calibration/presets
name: paper-calibration
description: >
  One configuration for RFNN, RFNN_WFO, RFNN_WDO and RFNN_WDFO, searched over the paper's
  unstated choices (MODEL.md [choose]) for the closest Case I Table 3: the worst entry's
  |log10(ours / paper)|. Held out: the same configuration with other RFNN seeds.
# 5 s: config/paper.yaml's reading of the unstated duration, the length rfnn reproduce (and
# --closest) runs. The entries fall as T^-1/2 (the start-up transient dominates the whole-run
# RMS), so the duration is a choice too, but one tune runs one duration; 4 s is the least
# Case III allows (docs/model.md, "Calibration against Table 3").
duration: 5.0
cases: [I]
controllers: [RFNN, RFNN_WFO, RFNN_WDO, RFNN_WDFO]
tune:
  trials: 400
  # CMA-ES: 400 trials reach worst 4.5x where TPE's 1200 stop at 6.2x (docs/model.md): the
  # objective is a smooth-ish valley over 10 continuous numbers, TPE's independent
  # per-parameter densities do not follow it (the 3 choices are sampled independently)
  sampler: cmaes
  seed: 2011
  parallel: 8            # trials per round: a round's 32 runs keep both workers busy
  objective:
    target: table3
    # worst, not mean: the issue's criterion "each entry within 2x" is a bound on the worst
    # entry (worst <= log10 2 = 0.301); a mean lets one entry sit at 20x while the seven
    # others are exact, which is the failure the calibration has to expose
    aggregate: worst
    diverged_value: 9.0  # decades charged for a diverged entry (any finite error is closer)
  train:
    seeds: [1]           # the RFNN's initial weights; seeds 1-3 move every entry < 15 %
  heldout:
    seeds: [2, 3]        # the best configuration with weights the tune never saw
  shared:
    controller_node.Lambda2:
      low: 1.0
      high: 1000.0
      per_joint: false
      why: "not given; the constrained case prints 10 with Lambda1 = 500; above 1000 one
        sample of delay or less destabilises (MODEL.md section 4)"
    controller_node.M_bar[0]:
      low: 0.039
      high: 5.85
      why: "0.01-1.5 x the joint-1 inertia 3.9 kg m2: the paper's law has no explicit
        feedback (0: the RFNN makes all of it; diverges here) up to the inertia itself;
        above 1.5x the sampled loop diverges at Lambda1 = 500"
    controller_node.M_bar[1]:
      low: 0.0048
      high: 0.72
      why: "0.01-1.5 x the joint-2 inertia 0.48 kg m2, as for joint 1"
    controller_node.y2_scale:
      low: 1.0e-4
      high: 1.0
      why: "rad/s, per joint: the learning error y2 / y2_scale sets the RFNN's rates against
        the paper's eta = 0.5; 1e-4 is the steady y2, 1 a network that barely learns"
    output_scale:
      factor: {controller_node.output_scale: [100.0, 20.0]}
      low: 0.1
      high: 10.0
      why: "factor on (100, 20) N m per unit network output: the torque the network can
        make; the paper gives no output scale"
    input_scale:
      factor: {controller_node.input_scale: [1.0e-3, 1.0e-2, 1.0e-3, 1.0e-2]}
      low: 0.1
      high: 100.0
      why: "factor on (1 mrad, 10 mrad/s): 'initialised within the maximum value of each
        input', from the steady error (0.1) to the transient's (100)"
    observer_start:
      factor:
        controller_node.sigma0_hat0: [775.0, 523.0]        # Table 2's sigma0
        controller_node.sigma3_hat0: [16120.0, 6276.0]     # sigma0 * sigma1
        controller_node.sigma4_hat0: [52.8, 17.0]          # sigma1 + sigma2
        controller_node.a_hat0: [0.3, 0.5]                 # a
      low: 0.5
      high: 1.0
      log: false
      why: "the friction observer's initial estimates as a fraction of Table 2: Fig. 7e-h
        shows them converging from below; 1 = started at the nominal values"
    observer_gain:
      factor:
        controller_node.eta_sigma0: 1.0e+7
        controller_node.eta_sigma3: 1.0e+9
        controller_node.eta_sigma4: 1.0e+5
        controller_node.eta_a: 1.0e-2
      low: 0.01
      high: 100.0
      why: "factor on config/paper.yaml's y2-driven adaptation gains: not given"
    controller_node.J_deadzone:
      low: 1.0e+3
      high: 1.0e+6
      why: "the deadzone width adaptation gain J of (46): not given"
    controller_node.d_max[1]:
      choices: [0.0, 200.0]
      why: "Table 2 gives a deadzone on joint 1 only: a width estimator on joint 1 only (0)
        or on both joints (200 N m)"
    plant_node.friction_model:
      choices: [elasto_plastic_constant_alpha, elasto_plastic, lugre]
      why: "the plant's friction model is not stated (MODEL.md section 2)"
    plant_node.command_delay_steps:
      choices: [0, 1]
      why: "the paper idealises a zero-delay sampled loop; one sample of delay is what a
        digital controller has"
