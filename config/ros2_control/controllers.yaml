# ros2_control controller manager for urdf/rfnn_arm_ros2_control.urdf: the two controllers
# rfnn_control's controller_node talks to (docs/nodes.md, "Driving a ros2_control arm").
#   joint_state_broadcaster  -> /joint_states (position, velocity, effort of every joint)
#   effort_controller        <- /effort_controller/commands (std_msgs/Float64MultiArray,
#                               one torque per joint below, in this order, held until the next)
# Start with the arm's hardware (or a simulator) through ros2_control_node and spawn both:
#   ros2 run controller_manager spawner joint_state_broadcaster effort_controller
controller_manager:
  ros__parameters:
    update_rate: 1000  # Hz: config/paper.yaml's dt = 1 ms

    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster

    effort_controller:
      type: effort_controllers/JointGroupEffortController

effort_controller:
  ros__parameters:
    # controller_node's command_joints must list the same names in this order
    joints:
      - joint1
      - joint2
