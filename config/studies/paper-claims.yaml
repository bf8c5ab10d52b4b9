# Where does the paper's claim hold that the friction observer cuts link 2's
# tracking error by more than an order of magnitude (Table 3: RFNN 2.62e-4 rad
# vs RFNN_WFO 8.97e-6 rad, 29x; our reproduction at the paper defaults: 1.2x)?
# Mapped over the RFNN's learning speed (y2_scale: the error it learns against
# is y2 / y2_scale, so a larger factor learns slower) and the explicit
# backstepping feedback's scale (M_bar factor; at 2x and more every variant
# diverges at Lambda = 500), for the four RFNN variants.
# Run: rfnn study paper-claims --out runs/paper-claims   (docs/studies.md)
name: paper-claims
description: >
  Link-2 friction-observer effect: RMS(RFNN)/RMS(RFNN_WFO) and
  RMS(RFNN_WDO)/RMS(RFNN_WDFO) over y2_scale x M_bar factors, Cases I and II.
duration: 5.0
cases: [I, II]
controllers: [RFNN, RFNN_WFO, RFNN_WDO, RFNN_WDFO]
grid:
  controller_node.y2_scale: {relative: [0.1, 0.3, 1.0, 3.0, 10.0, 30.0]}
  controller_node.M_bar: {relative: [0.1, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5]}
seeds: [1, 2]
report:
  - kind: ratio_heatmap
    title: RMS(RFNN) / RMS(RFNN_WFO), link 2, whole run
    x: controller_node.y2_scale
    y: controller_node.M_bar
    x_factor: true
    y_factor: true
    x_default: 1.0
    y_default: 1.0
    x_label: y2_scale factor (larger = slower learning)
    y_label: M_bar factor
    numerator: RFNN
    denominator: RFNN_WFO
    metric: rms_2
    threshold: 10
  - kind: ratio_heatmap
    title: RMS(RFNN_WDO) / RMS(RFNN_WDFO), link 2, whole run
    x: controller_node.y2_scale
    y: controller_node.M_bar
    x_factor: true
    y_factor: true
    x_default: 1.0
    y_default: 1.0
    x_label: y2_scale factor (larger = slower learning)
    y_label: M_bar factor
    numerator: RFNN_WDO
    denominator: RFNN_WDFO
    metric: rms_2
    threshold: 10
  - kind: ratio_heatmap
    title: RMS(RFNN) / RMS(RFNN_WFO), link 2, after the 0.5 s transient
    x: controller_node.y2_scale
    y: controller_node.M_bar
    x_factor: true
    y_factor: true
    x_default: 1.0
    y_default: 1.0
    x_label: y2_scale factor (larger = slower learning)
    y_label: M_bar factor
    numerator: RFNN
    denominator: RFNN_WFO
    metric: rms_after_2
    threshold: 10
  - {kind: divergence}
