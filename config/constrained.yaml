# The constrained task (Section 5.2): load on top of paper.yaml
#   --ros-args --params-file config/paper.yaml --params-file config/constrained.yaml
# End effector on the line y = 1 m; free coordinate s = x along the line (m);
# reference s_d = 0.45 + 0.2 sin(2.5 t) m: the line reference from (0.65, 1) to
# (0.25, 1) with period 2 pi / 2.5 s and phase -pi/2.
plant_node:
  ros__parameters:
    task: "constrained"

controller_node:
  ros__parameters:
    task: "constrained"

trajectory_node:
  ros__parameters:
    reference: "line"
    line_start: [0.65, 1.0]
    line_end: [0.25, 1.0]
    line_period: 2.5132741228718345
    line_phase: -1.5707963267948966
