# Does RFNN_WDFO's advantage survive a plant that is not the one it was tuned
# on? 1000 paired Monte Carlo draws (every controller sees the same 1000
# plants): friction sigma0, sigma1, sigma2 and the Stribeck levels Ts, Tc
# +-30 % (Ts and Tc share one factor per joint, so Tc <= Ts holds), deadzone
# widths +-50 %, a tip payload of 0-1 kg (the point mass at the end of link 2,
# m2 + payload; the controllers keep their nominal models).
# Run: rfnn study robustness --out runs/robustness   (docs/studies.md)
name: robustness
description: >
  1000 paired draws of friction (+-30 %), deadzone (+-50 %) and a 0-1 kg tip
  payload, Case I, every controller.
duration: 5.0
cases: [I]
controllers: [PD, RFNN, RFNN_WFO, RFNN_WDO, RFNN_WDFO, CT_LuGre, PID_FF, IDEAL]
monte_carlo:
  n: 1000
  seed: 2011
  parameters:
    plant_node.sigma0: {uniform: [0.7, 1.3], relative: true}
    plant_node.sigma1: {uniform: [0.7, 1.3], relative: true}
    plant_node.sigma2: {uniform: [0.7, 1.3], relative: true}
    plant_node.Ts: {uniform: [0.7, 1.3], relative: true, group: stribeck}
    plant_node.Tc: {uniform: [0.7, 1.3], relative: true, group: stribeck}
    plant_node.deadzone_plus: {uniform: [0.5, 1.5], relative: true}
    plant_node.deadzone_minus: {uniform: [0.5, 1.5], relative: true}
    plant_node.m2: {uniform: [0.0, 1.0], add: true}
report:
  - {kind: ecdf, metric: rms_after_1, title: 'ECDF of RMS y1, link 1, after 0.5 s'}
  - {kind: ecdf, metric: rms_after_2, title: 'ECDF of RMS y1, link 2, after 0.5 s'}
  # pairs: the comparisons the report words with intervals (the paper's claims: each estimator
  # helps; and the learning controllers against the model-based baseline)
  - kind: win_rate
    metric: rms_after_1
    title: 'Paired win rate, link 1 (RMS after 0.5 s)'
    pairs: [[RFNN_WFO, RFNN], [RFNN_WDO, RFNN], [RFNN_WDFO, RFNN_WFO], [RFNN_WDFO, RFNN_WDO],
            [RFNN_WDFO, CT_LuGre]]
  - kind: win_rate
    metric: rms_after_2
    title: 'Paired win rate, link 2 (RMS after 0.5 s)'
    pairs: [[RFNN_WFO, RFNN], [RFNN_WDO, RFNN], [RFNN_WDFO, RFNN_WFO], [RFNN_WDFO, RFNN_WDO],
            [RFNN_WDFO, CT_LuGre]]
  - {kind: divergence}
