# Driving an arm on ros2_control's topics (docs/nodes.md, "Driving a ros2_control arm"):
# joint_state_broadcaster's /joint_states and a JointGroupEffortController's
# /effort_controller/commands at 1 kHz (config/ros2_control/controllers.yaml), the
# controller and the trajectory node on their own ROS clock. Loaded after paper.yaml:
#   ros2 run rfnn_control trajectory_node --ros-args \
#       --params-file config/paper.yaml --params-file config/ros2_control.yaml
#   ros2 run rfnn_control controller_node --autostart --ros-args \
#       --params-file config/paper.yaml --params-file config/ros2_control.yaml
# (add -p use_sim_time:=true against a simulator that publishes /clock).
/**:
  ros__parameters:
    # the joints of q1, q2 as the URDF and the hardware name them (urdf/rfnn_arm.urdf)
    joints: ["joint1", "joint2"]
    # the ROS clock: the reference starts at the first state answered after activation
    time_base: "clock"

trajectory_node:
  ros__parameters:
    # chunks of 0.5 s: the reference stays 1-1.5 s ahead of the controller, so a
    # trajectory node the host does not schedule for a while leaves it nothing missing
    horizon: 500

controller_node:
  ros__parameters:
    # the effort controller's `joints`, in its order (config/ros2_control/controllers.yaml)
    command_joints: ["joint1", "joint2"]
    # a best-effort subscription takes reliable (joint_state_broadcaster) and
    # best-effort publishers alike; it never waits for a lost state
    state_qos: "best_effort"
    # Gains stable with the delay of a free-running loop: the command computed from
    # state k acts from about state k+1 (it is held by the effort controller until the
    # next one). config/realtime.yaml's conservative preset, restated: the paper's
    # Lambda = 500 diverges with one sample of delay (MODEL.md section 4)
    Lambda1: [100.0, 100.0]
    Lambda2: [100.0, 100.0]
    input_scale: [1.0e-2, 0.1, 1.0e-2, 0.1]
    y2_scale: [1.0e-2, 1.0e-2]
    deadzone_selector: "effort"
    J_deadzone: 1.0e+4
    # the output: joint 1 needs ~130 Nm on the circle (gravity ~40 Nm, its deadzone
    # 60 Nm, friction), joint 2 ~9 Nm; the rate limit smooths the pre-compensator's
    # switch over a few ms and any step (in-process with a held command and 50 ms
    # stalls: the same error as without it, docs/nodes.md)
    effort_limits: [200.0, 50.0]
    effort_rate_limits: [20000.0, 5000.0]
    # from the arm's position to the circle in 1 s, no torque step at the start
    approach_time: 1.0
    # a fault sends this (joints order) and the controller goes inactive
    safe_command: [0.0, 0.0]
    # no state (or no reference for the state) this long is a fault. On a real-time host
    # 20-50 ms; a desktop sharing its 2 cores with other work stalls a Python process for
    # 100-200 ms now and then (the arm of test/test_ros2_control.py too)
    state_timeout: 0.5
    reference_timeout: 0.5
    stamp_tolerance: 0.5
    # the state period (its median or its mean) within 0.5 .. 2 ms: an arm on a loaded
    # host publishes unevenly (a Python arm here: 600-900 states/s, in bursts); 100 Hz
    # against dt = 1 ms faults
    period_tolerance: 1.0
    position_min: [-3.1416, -3.1416]
    position_max: [3.1416, 3.1416]
    velocity_limits: [10.0, 10.0]
    # 10 mrad: about 100x the error free-running here, a third of the circle in joint space
    # (a frozen sensor trips it in about a second)
    max_tracking_error: 0.01
